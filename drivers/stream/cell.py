"""The cell a trajectory was planned for, as the controller must be set up before it moves.

A plan for a tool refers to that tool's TCP and payload (the sidecar records both). Before the
first motion every way sets them on the controller: ``servoj`` through ur_rtde
(``RTDEControlInterface.setTcp`` / ``setPayload``), ``registers`` and ``program`` in the
program itself (``set_tcp`` / ``set_payload`` before its first move). A bare flange without
payload sets nothing, as the exported programs do.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class CellSetup:
    """The TCP and payload the controller is set to before the run moves.

    Attributes:
        tcp_m_rad: the TCP in the flange frame, ``[x, y, z, rx, ry, rz]`` (m, rad), 6 values.
        payload_kg: the payload, kg (>= 0).
        payload_cog_m: its centre of gravity in the flange frame, m, 3 values.
    """

    tcp_m_rad: tuple[float, ...] = (0.0,) * 6
    payload_kg: float = 0.0
    payload_cog_m: tuple[float, ...] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        tcp = tuple(float(v) for v in self.tcp_m_rad)
        cog = tuple(float(v) for v in self.payload_cog_m)
        if len(tcp) != 6 or len(cog) != 3 or not all(math.isfinite(v) for v in tcp + cog):
            raise ValueError(f"a cell needs a TCP of 6 and a cog of 3 finite values, got "
                             f"{self.tcp_m_rad!r}, {self.payload_cog_m!r}")  # fmt: skip
        if not (math.isfinite(self.payload_kg) and self.payload_kg >= 0.0):
            raise ValueError(f"payload {self.payload_kg!r} kg must be finite and >= 0")
        object.__setattr__(self, "tcp_m_rad", tcp)
        object.__setattr__(self, "payload_cog_m", cog)
        object.__setattr__(self, "payload_kg", float(self.payload_kg))

    @property
    def is_bare(self) -> bool:
        """A bare flange without payload: nothing to set."""
        return not any(self.tcp_m_rad) and self.payload_kg == 0.0

    def program_kwargs(self) -> dict[str, Any]:
        """Keyword arguments of the program renderers (``tcp_m_rad``, ``payload_kg``,
        ``payload_cog_m``); empty for a bare flange."""
        if self.is_bare:
            return {}
        return {"tcp_m_rad": self.tcp_m_rad, "payload_kg": self.payload_kg,
                "payload_cog_m": self.payload_cog_m}  # fmt: skip

    def program_lines(self) -> list[str]:
        """The URScript statements that set this cell (none for a bare flange)."""
        from urscript.servoj_program import cell_setup_lines

        kwargs = self.program_kwargs()
        if not kwargs:
            return []
        return cell_setup_lines(kwargs["tcp_m_rad"], kwargs["payload_kg"], kwargs["payload_cog_m"])

    def text(self) -> str:
        """``"TCP [...] (m, rad), payload 2 kg at [...] m"``."""
        return (f"TCP {list(self.tcp_m_rad)} (m, rad), payload {self.payload_kg:g} kg at "
                f"{list(self.payload_cog_m)} m")  # fmt: skip
