"""The TCP and payload a generated program sets before it moves (``set_tcp``, ``set_payload``).

A plan for a tool refers to that tool's TCP: the controller's TCP pose, its TCP speed limit
and its protective checks must refer to the same tool, so every program urtraj generates for
such a plan says ``set_tcp`` and ``set_payload`` before its first move. A bare flange without
payload sets nothing, so programs of such plans stay as they were.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from .errors import ExportParameterError
from .parameters import format_float, format_float_list


@dataclass(frozen=True)
class ToolSetup:
    """What a program sets before it moves; a field left None is not set.

    Attributes:
        tcp_m_rad: the TCP in the flange frame, ``[x, y, z, rx, ry, rz]`` (m, rad), 6 values.
        payload_kg: the payload, kg (>= 0).
        payload_cog_m: its centre of gravity in the flange frame, m, 3 values (None: origin).
    """

    tcp_m_rad: Sequence[float] | None = None
    payload_kg: float | None = None
    payload_cog_m: Sequence[float] | None = None

    def lines(self) -> list[str]:
        """The ``set_tcp(p[...])`` and ``set_payload(m, [...])`` statements, in that order.

        Raises:
            ExportParameterError: a TCP of not 6 finite values, a negative or non-finite
                payload, or a centre of gravity of not 3 finite values.
        """
        out = []
        if self.tcp_m_rad is not None:
            tcp = [float(v) for v in self.tcp_m_rad]
            if len(tcp) != 6 or not all(math.isfinite(v) for v in tcp):
                raise ExportParameterError(f"tcp {self.tcp_m_rad!r} needs 6 finite values (m, "
                                           "rad)", parameter="tcp_m_rad",
                                           value=self.tcp_m_rad)  # fmt: skip
            out.append(f"set_tcp(p{format_float_list(tcp)})")
        if self.payload_kg is not None:
            mass, given = self.payload_kg, self.payload_cog_m
            cog = [0.0, 0.0, 0.0] if given is None else [float(v) for v in given]
            if (
                not (math.isfinite(mass) and mass >= 0)
                or len(cog) != 3
                or not all(math.isfinite(v) for v in cog)
            ):
                raise ExportParameterError(
                    f"payload {mass!r} kg at {given!r} m: needs a mass >= 0 kg and 3 finite "
                    "centre-of-gravity values", parameter="payload_kg", value=mass,
                )  # fmt: skip
            out.append(f"set_payload({format_float(float(mass))}, {format_float_list(cog)})")
        return out
