"""The cell a trajectory was planned for, as the controller must be set up before it moves.

A plan for a tool refers to that tool's TCP and payload (the sidecar records both). Before the
first motion every way sets them on the controller: ``servoj`` through ur_rtde
(``RTDEControlInterface.setTcp`` / ``setPayload``), ``registers`` and ``program`` in the
program itself (``set_tcp`` / ``set_payload`` before its first move). A bare flange without
payload sets nothing, as the exported programs do.

The cell also names the arm the plan is for (model and calibrated table): before anything
moves, :func:`check_arm` compares it with what the robot reports on its primary interface and
refuses another model or another table (:class:`ArmMismatch`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from drivers.stream.preflight import PreflightError
from urscript.tool_setup import ToolSetup


@dataclass(frozen=True)
class CellSetup:
    """The TCP and payload the controller is set to before the run moves.

    Attributes:
        tcp_m_rad: the TCP in the flange frame, ``[x, y, z, rx, ry, rz]`` (m, rad), 6 values.
        payload_kg: the payload, kg (>= 0).
        payload_cog_m: its centre of gravity in the flange frame, m, 3 values.
        robot: the model the plan is for (``"ur5"``), or None when unknown (a bare CSV).
        calibration_checksum: the calibrated table planned for
            (:attr:`planner.calibration.ArmCalibration.checksum`), None for the nominal table.
    """

    tcp_m_rad: tuple[float, ...] = (0.0,) * 6
    payload_kg: float = 0.0
    payload_cog_m: tuple[float, ...] = (0.0, 0.0, 0.0)
    robot: str | None = None
    calibration_checksum: str | None = None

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

    def tool_setup(self) -> ToolSetup | None:
        """What the generated programs set before they move (None for a bare flange)."""
        if self.is_bare:
            return None
        return ToolSetup(self.tcp_m_rad, self.payload_kg, self.payload_cog_m)

    def program_lines(self) -> list[str]:
        """The URScript statements that set this cell (none for a bare flange)."""
        tool = self.tool_setup()
        return [] if tool is None else tool.lines()

    def text(self) -> str:
        """``"TCP [...] (m, rad), payload 2 kg at [...] m"``."""
        return (f"TCP {list(self.tcp_m_rad)} (m, rad), payload {self.payload_kg:g} kg at "
                f"{list(self.payload_cog_m)} m")  # fmt: skip


class ArmMismatch(PreflightError):
    """The robot reports another model or calibrated table than the plan's (nothing moved).

    Attributes:
        quantity: ``"model"`` or ``"calibration"``; planned, reported: the two values.
    """

    def __init__(self, message: str, *, quantity: str, planned: str, reported: str) -> None:
        self.quantity, self.planned, self.reported = quantity, planned, reported
        super().__init__(message)


def check_arm(host: str, cell: CellSetup, name: str = "the trajectory",
              port: int | None = None) -> None:  # fmt: skip
    """Refuse a plan for another arm than the one at ``host``: another model, or (when the
    controller reports its kinematics info) another calibrated table; a nominal plan is for
    the nominal table's checksum. Nothing is compared when ``cell.robot`` is None.

    Raises:
        ArmMismatch: on a mismatch (``name`` is the plan in the message).
        drivers.stream.primary_client.PrimaryClientError: the primary interface could not be
            read.
    """
    from drivers.stream.primary_client import PRIMARY_PORT, read_identity
    from planner.calibration import ArmCalibration

    if cell.robot is None:
        return
    identity = read_identity(host, PRIMARY_PORT if port is None else port)
    if identity.robot != cell.robot:
        raise ArmMismatch(
            f"refused: {name} was planned for a {cell.robot}, the robot at {host} reports a "
            f"{identity.robot} (software {identity.version_text}); plan for that model "
            "(--force skips this check)", quantity="model", planned=cell.robot,
            reported=identity.robot,
        )  # fmt: skip
    if identity.calibration_checksum is None:
        return
    planned = cell.calibration_checksum
    expected = ArmCalibration(cell.robot).checksum if planned is None else planned
    if identity.calibration_checksum != expected:
        what = (f"the nominal {cell.robot} table (checksum {expected})" if planned is None
                else f"calibration {planned}")  # fmt: skip
        raise ArmMismatch(
            f"refused: {name} was planned for {what}, the robot at {host} reports calibration "
            f"{identity.calibration_checksum}; read it with urtraj calibration --host {host} "
            "--out cal.toml and plan with --calibration cal.toml (--force skips this check)",
            quantity="calibration", planned=expected, reported=identity.calibration_checksum,
        )  # fmt: skip
