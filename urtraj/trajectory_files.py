"""Load a trajectory CSV with the limits it travels with (its ``.meta.json`` sidecar).

Exporters and drivers re-check every sample against these limits before they write a
program or stream a setpoint. A bare CSV (no sidecar) is checked against the robot model's
own joint range and speed limits. Whatever its source, a trajectory is refused as truncated
(exit 2) when it does not end at rest (:func:`planner.check.check_ends_at_rest`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from planner.check import JointLimits, check_ends_at_rest, check_trajectory
from planner.controllers import DEFAULT_CONTROLLER, get_generation
from planner.errors import InfeasibleTrajectoryError
from planner.robot import RobotModel
from planner.trajectory import Trajectory, TrajectoryFormatError

from .errors import EXIT_CONTROLLER, EXIT_REFUSED, UserError
from .sidecar import Sidecar, read_sidecar

if TYPE_CHECKING:  # pragma: no cover - typing only
    from drivers.stream.cell import CellSetup
    from drivers.stream.primary_client import PrimaryClientError


@dataclass(frozen=True)
class LoadedTrajectory:
    """A trajectory file and what it is checked against.

    Attributes:
        path: the CSV.
        trajectory: the samples.
        robot: robot model (from the sidecar, else from the controller).
        limits: what every sample is checked against.
        sidecar: the validated sidecar, or None for a bare CSV.
    """

    path: Path
    trajectory: Trajectory
    robot: RobotModel
    limits: JointLimits
    sidecar: Sidecar | None = field(default=None)

    @property
    def metadata(self) -> dict[str, Any]:
        """The sidecar's content ({} for a bare CSV)."""
        return {} if self.sidecar is None else self.sidecar.content

    @property
    def controller(self) -> str:
        """The controller generation the robot runs on (``"cb3"``, ``"e-series"``)."""
        return self.robot.controller_generation

    @property
    def limits_source(self) -> str:
        """Where the limits came from, for messages and program headers."""
        return (
            f"sidecar {self.sidecar.path.name}"
            if self.sidecar is not None
            else "robot model (no sidecar)"
        )


def load_trajectory(path: str | Path, controller: str | None) -> LoadedTrajectory:
    """Read ``path`` and its sidecar; :class:`UserError` (exit 2) on any format problem.

    ``controller`` is the generation the command targets (``"cb3"``, ``"e-series"``), or None
    to follow the sidecar's robot (a bare CSV then assumes cb3). A sidecar for a robot of
    another generation, one that does not describe the CSV, and a trajectory that does not end
    at rest are refused (exit 2).
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise UserError(f"{p}: file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise UserError(f"{p}: cannot read: {exc}") from None
    try:
        traj = Trajectory.from_csv_text(text)
    except TrajectoryFormatError as exc:
        raise UserError(f"{p}: {exc}") from None
    sidecar = read_sidecar(p)
    if sidecar is not None:
        if controller is not None:
            sidecar.check_controller(controller)
        sidecar.check_describes(traj)
        robot = sidecar.robot
        limits = JointLimits.for_robot(robot, sidecar.limits, arm=sidecar.arm)
        if sidecar.world is not None:  # every sample re-checked against the cell too
            from dataclasses import replace

            from planner.collision import CollisionModel

            limits = replace(limits, collision=CollisionModel(sidecar.world, sidecar.arm))
    else:
        robot = get_generation(controller or DEFAULT_CONTROLLER).default_robot
        limits = JointLimits.for_robot(robot)
    try:
        check_ends_at_rest(traj, limits)
    except InfeasibleTrajectoryError as exc:
        raise UserError(f"{p}: refused: {exc}") from None
    return LoadedTrajectory(p, traj, robot, limits, sidecar)


def recheck(loaded: LoadedTrajectory, control_period_s: float, controller: str) -> None:
    """Every sample against the limits and the period; :class:`UserError` exit 3 on violation."""
    try:
        check_trajectory(loaded.trajectory, loaded.limits, control_period_s, controller)
    except InfeasibleTrajectoryError as exc:
        raise UserError(
            f"{loaded.path}: refused: {exc} (limits from {loaded.limits_source})",
            EXIT_REFUSED,
        ) from None


def check_calibration_matches(loaded: LoadedTrajectory, calibration: str | Path) -> None:
    """Refuse (exit 3) a trajectory planned for another table than the arm's calibration file
    ``calibration``: the sidecar's ``calibration_checksum`` must be the file's checksum (a
    nominal plan, or a bare CSV, has none and is refused for a calibrated arm).

    Raises:
        UserError: exit 2 when the file is unreadable or for another model; exit 3 when the
            checksums differ.
    """
    from planner.calibration import CalibrationError, read_calibration

    try:
        cal = read_calibration(calibration)
    except CalibrationError as exc:
        raise UserError(str(exc)) from None
    if cal.robot != loaded.robot.name:
        raise UserError(f"--calibration {calibration}: for a {cal.robot}, the trajectory was "
                        f"planned for a {loaded.robot.name}")  # fmt: skip
    planned = None if loaded.sidecar is None else loaded.sidecar.calibration_checksum
    if planned != cal.checksum:
        what = "the nominal table" if planned is None else f"calibration {planned}"
        raise UserError(
            f"refused: {loaded.path.name} was planned for {what}, the arm's calibration "
            f"{calibration} is {cal.checksum}; re-plan with --calibration {calibration} "
            "(--force skips this check)", EXIT_REFUSED,
        )  # fmt: skip


def check_robot_matches(loaded: LoadedTrajectory, host: str, port: int | None = None) -> None:
    """Refuse (exit 3) a trajectory for another arm than the one at ``host`` reports on its
    primary interface (:func:`drivers.stream.cell.check_arm`: another model, or another
    calibrated table when it reports its kinematics info). A bare CSV names no model and no
    table, so it is not compared.

    Raises:
        UserError: exit 3 on a mismatch; exit 4 when the controller's model cannot be read.
    """
    from drivers.stream.cell import ArmMismatch, check_arm
    from drivers.stream.primary_client import PrimaryClientError

    try:
        check_arm(host, cell_of(loaded), loaded.path.name, port)
    except ArmMismatch as exc:
        raise UserError(str(exc), EXIT_REFUSED) from None
    except PrimaryClientError as exc:
        raise identity_unreadable(host, exc) from None


def identity_unreadable(host: str, exc: PrimaryClientError) -> UserError:
    """The exit-4 error of a controller whose model and calibration could not be read."""
    return UserError(
        f"cannot read the robot's model and calibration from {host}:{exc.port} (primary "
        f"interface): {exc}; --force skips this check", EXIT_CONTROLLER,
    )  # fmt: skip


def cell_of(loaded: LoadedTrajectory) -> CellSetup:
    """The cell a loaded trajectory was planned for (its sidecar's TCP, payload, model and
    calibration checksum; a bare flange of no known model for a bare CSV)."""
    from drivers.stream.cell import CellSetup

    side = loaded.sidecar
    if side is None:
        return CellSetup()
    return CellSetup(side.tcp_m_rad, side.payload_kg, side.payload_cog_m, side.robot.name,
                     side.calibration_checksum)  # fmt: skip


FORCE_WARNING = "--force: the robot's model and calibration were not compared with the plan's"
"""The line ``--force`` prints where it skips :func:`check_robot_matches`."""
