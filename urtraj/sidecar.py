"""The trajectory sidecar ``TRAJ.meta.json``: its format, its one writer and its one reader.

``urtraj plan`` writes ``TRAJ.csv`` and, beside it, ``TRAJ.meta.json``: the robot, rate and
limits the trajectory was planned with. ``export``, ``stream``, ``compare`` and ``demo`` read it
back through :func:`read_sidecar`, which validates it as strictly as a scenario: a sidecar that
is malformed, asks for more than the robot can do, belongs to another controller generation or
does not describe its CSV is bad input (:class:`SidecarError`, exit 2, one line).

The format is a JSON object (units in the key names)::

    key              required  value
    generator        no        string, "urtraj X.Y.Z"
    scenario         no        string, the scenario's name
    robot            yes       string, a model of planner.robot.ROBOTS ("ur5", "ur10e", ...)
    rate_hz          yes       number, the CSV's sample rate: a UR control rate (125 or 500 Hz)
    sample_period_s  no        number, 1 / rate_hz, s
    total_time_s     yes       number > 0, s: the CSV's rows run from t = 0 to t = total_time_s
    key_times_s      no        list of numbers, s, non-decreasing within [0, total_time_s]
    ik_branch        no        {"index": 0-7, "label": string} or null
    feasible         no        true or false
    limits           yes       planner.limits.Limits.to_json(): SI units, the keys name them;
                               joint speed and acceleration at most the robot's maxima
    tcp_m_rad        no        6 numbers, the TCP in the flange frame [x, y, z, rx, ry, rz]
                               (m, rad) the poses refer to; absent (older sidecars): the flange
    payload_kg       no        number, 0 .. the robot's rated payload, kg (absent: 0)
    payload_cog_m    no        3 numbers, the payload's centre of gravity in the flange frame, m
    calibration_checksum  no   8 hex digits (planner.calibration.ArmCalibration.checksum) of the
                               calibrated table planned for, or null for the nominal table
    calibration_deltas    no   the calibration planned for (with calibration_checksum, whose
                               checksum it must have): {"delta_a_m", "delta_d_m",
                               "delta_alpha_rad", "delta_theta_rad"}, 6 numbers each (m, rad),
                               within the plausible deltas; the arm the safety limits
                               (limits.safety) are re-checked on
    collision        no        planner.geometry.World.to_json(): the cell's obstacles (base
                               frame, m), clearances (m) and tool capsules; every delivery
                               re-checks the clearance of every sample and between samples

Checks against the CSV (:meth:`Sidecar.check_describes`): its sample period is
``1 / rate_hz`` (within :data:`PERIOD_TOLERANCE_S`), its first row is at t = 0 and its last at
``total_time_s`` (each within half a sample period; a last row earlier than that is a
truncated trajectory). Against the command (:meth:`Sidecar.check_controller`): the robot runs
on the controller generation the command targets.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from planner.controllers import CONTROL_RATES_HZ, PERIOD_TOLERANCE_S, RATES_TEXT
from planner.errors import ScenarioError
from planner.limits import Limits, LimitsFormatError
from planner.robot import RobotModel, get_robot
from planner.scenario import MAX_TCP_OFFSET_MM
from planner.trajectory import Trajectory

from . import __version__
from .errors import UserError
from .files import write_json

if TYPE_CHECKING:  # pragma: no cover - typing only
    from planner.calibration import ArmCalibration
    from planner.geometry import World
    from planner.result import PlanResult

SUFFIX = ".meta.json"
MAX_SIDECAR_BYTES = 1 << 20
"""Largest sidecar read, bytes (a planned one is about 2 KB)."""

_NUMBER = (int, float)
_SCHEMA: dict[str, tuple[tuple[type, ...], bool]] = {
    "generator": ((str,), False),
    "scenario": ((str,), False),
    "robot": ((str,), True),
    "rate_hz": (_NUMBER, True),
    "sample_period_s": (_NUMBER, False),
    "total_time_s": (_NUMBER, True),
    "key_times_s": ((list,), False),
    "ik_branch": ((dict, type(None)), False),
    "feasible": ((bool,), False),
    "limits": ((dict,), True),
    "tcp_m_rad": ((list,), False),
    "payload_kg": (_NUMBER, False),
    "payload_cog_m": ((list,), False),
    "calibration_checksum": ((str, type(None)), False),
    "calibration_deltas": ((dict,), False),
    "collision": ((dict,), False),
}
"""key -> (accepted JSON types, required)."""


class SidecarError(UserError):
    """A sidecar is unreadable, malformed, or does not fit its CSV or the command (exit 2).

    Attributes:
        path: the sidecar file.
        key: the offending key (``"limits.joint_velocity_rad_s"``), or ``""``.
    """

    def __init__(self, path: Path | str, message: str, *, key: str = "") -> None:
        self.path, self.key = Path(path), key
        where = f"{path}, key {key}" if key else str(path)
        super().__init__(f"{where}: {message}")


@dataclass(frozen=True)
class Sidecar:
    """A validated sidecar.

    Attributes:
        path: the ``TRAJ.meta.json`` file.
        robot: the robot model the trajectory was planned for.
        rate_hz: the sample rate, Hz.
        total_time_s: the trajectory's duration, s.
        limits: the planner's limits (joint speed and acceleration within the robot's maxima).
        content: the JSON object as read.
        tcp_m_rad: the TCP in the flange frame (m, rad), (6,); zeros for the bare flange.
        payload_kg: the payload, kg.
        payload_cog_m: its centre of gravity in the flange frame, m, (3,).
        calibration_checksum: the calibrated table's checksum, or None (nominal table).
        calibration: the calibration planned for, when the sidecar records its deltas.
        world: the cell's collision world, or None (none was planned with).
    """

    path: Path
    robot: RobotModel
    rate_hz: float
    total_time_s: float
    limits: Limits
    content: dict[str, Any]
    tcp_m_rad: tuple[float, ...] = (0.0,) * 6
    payload_kg: float = 0.0
    payload_cog_m: tuple[float, ...] = (0.0, 0.0, 0.0)
    calibration_checksum: str | None = None
    calibration: ArmCalibration | None = None
    world: World | None = None

    @property
    def arm(self) -> RobotModel:
        """The arm as planned: the calibrated table (when recorded) carrying the TCP."""
        base = self.robot if self.calibration is None else self.calibration.apply(self.robot)
        return base.with_tcp(self.tcp_m_rad)

    @property
    def scenario(self) -> str:
        """The scenario's name, or ``""``."""
        return str(self.content.get("scenario", ""))

    def check_controller(self, controller: str) -> None:
        """Refuse a sidecar whose robot does not run on ``controller`` (``"cb3"``, ...)."""
        if self.robot.controller_generation != controller:
            raise SidecarError(
                self.path,
                f"the trajectory was planned for a {self.robot.name}, a robot of the "
                f"{self.robot.controller_generation} controller generation, not {controller}",
                key="robot",
            )

    def check_describes(self, traj: Trajectory) -> None:
        """Refuse a CSV that the sidecar does not describe: another rate, or another span
        (a last row before ``total_time_s`` is a truncated trajectory)."""
        period = 1.0 / self.rate_hz
        if abs(traj.sample_period_s - period) > PERIOD_TOLERANCE_S:
            raise SidecarError(
                self.path,
                f"{self.rate_hz:g} Hz does not match the CSV, sampled every "
                f"{traj.sample_period_s:.9g} s ({1.0 / traj.sample_period_s:.6g} Hz)",
                key="rate_hz",
            )
        first, last, half = float(traj.t_s[0]), float(traj.t_s[-1]), period / 2
        if abs(first) > half:
            raise SidecarError(
                self.path, f"the CSV's first row is at t = {first:.6g} s, not at 0 s", key="t_s"
            )
        if last < self.total_time_s - half:
            raise SidecarError(
                self.path,
                f"refused as truncated: the CSV's last row is at t = {last:.6g} s, before the "
                f"trajectory's end at {self.total_time_s:.6g} s",
                key="total_time_s",
            )
        if last > self.total_time_s + half:
            raise SidecarError(
                self.path,
                f"{self.total_time_s:.6g} s, but the CSV runs to t = {last:.6g} s: the sidecar "
                "describes another trajectory",
                key="total_time_s",
            )


def sidecar_path(trajectory_csv: str | Path) -> Path:
    """``TRAJ.csv`` -> ``TRAJ.meta.json`` (same folder)."""
    p = Path(trajectory_csv)
    return p.with_name(p.stem + SUFFIX)


def sidecar_content(result: PlanResult) -> dict[str, Any]:
    """The sidecar of a planned trajectory (the format above)."""
    s = result.summary()
    return {
        "generator": f"urtraj {__version__}",
        "scenario": s["scenario"],
        "robot": s["robot"],
        "rate_hz": s["rate_hz"],
        "sample_period_s": 1.0 / s["rate_hz"],
        "total_time_s": s["total_time_s"],
        "key_times_s": s["key_times_s"],
        "ik_branch": s["ik_branch"],
        "feasible": s["feasible"],
        "limits": s["limits"],
        "tcp_m_rad": list(result.scenario.robot.tcp_in_flange_m_rad),
        "payload_kg": result.scenario.payload_kg,
        "payload_cog_m": list(result.scenario.payload_cog_m),
        "calibration_checksum": None
        if result.scenario.calibration is None
        else result.scenario.calibration.checksum,
        **_calibration_deltas(result.scenario.calibration),
        **(
            {}
            if result.collision_world is None
            else {"collision": result.collision_world.to_json()}
        ),
    }


_DELTA_KEYS = ("delta_a_m", "delta_d_m", "delta_alpha_rad", "delta_theta_rad")


def _calibration_deltas(calibration: ArmCalibration | None) -> dict[str, Any]:
    if calibration is None:
        return {}
    return {"calibration_deltas": {k: list(getattr(calibration, k)) for k in _DELTA_KEYS}}


def write_sidecar(trajectory_csv: str | Path, result: PlanResult) -> Path:
    """Atomically write the sidecar of ``result`` beside ``trajectory_csv``; returns its path."""
    path = sidecar_path(trajectory_csv)
    write_json(path, sidecar_content(result))
    return path


def read_sidecar(trajectory_csv: str | Path) -> Sidecar | None:
    """The validated sidecar of ``trajectory_csv``, or None when it has none.

    Raises:
        SidecarError: unreadable or invalid (see :func:`parse_sidecar`).
    """
    path = sidecar_path(trajectory_csv)
    try:
        with path.open("rb") as fh:
            data = fh.read(MAX_SIDECAR_BYTES + 1)
    except FileNotFoundError:
        return None
    except OSError as exc:
        raise SidecarError(path, f"cannot read: {exc.strerror or exc}") from None
    if len(data) > MAX_SIDECAR_BYTES:
        raise SidecarError(path, f"larger than {MAX_SIDECAR_BYTES} bytes: not a sidecar")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise SidecarError(path, f"not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    return parse_sidecar(text, path=path)


def _no_duplicates(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in pairs:
        if key in out:
            raise ValueError(f"duplicate key {key!r}")
        out[key] = value
    return out


def parse_sidecar(text: str, *, path: Path | str) -> Sidecar:
    """Parse and validate sidecar JSON text (the format above; ``path`` names it in errors).

    Raises:
        SidecarError: naming the key, the value and its unit.
    """
    try:
        data = json.loads(text, object_pairs_hook=_no_duplicates)
    except json.JSONDecodeError as exc:
        raise SidecarError(
            path, f"not JSON: {exc.msg} (line {exc.lineno} column {exc.colno})"
        ) from None
    except ValueError as exc:  # a duplicate key
        raise SidecarError(path, f"not a valid sidecar: {exc}") from None
    except RecursionError:
        raise SidecarError(path, "not a valid sidecar: nested too deeply") from None
    if not isinstance(data, dict):
        raise SidecarError(path, f"must be a JSON object, got {type(data).__name__}")
    for key, value in data.items():
        if key not in _SCHEMA:
            raise SidecarError(path, f"unknown key (allowed: {', '.join(_SCHEMA)})", key=key)
        types, _ = _SCHEMA[key]
        if (isinstance(value, bool) and bool not in types) or not isinstance(value, types):
            raise SidecarError(path, f"has the wrong type ({_json_type(value)})", key=key)
    for key, (_, required) in _SCHEMA.items():
        if required and key not in data:
            raise SidecarError(path, "is required", key=key)
    try:
        robot = get_robot(data["robot"])
    except ScenarioError:
        raise SidecarError(path, f"unknown robot model {data['robot']!r}", key="robot") from None
    rate_hz = _finite(path, "rate_hz", data["rate_hz"], "Hz")
    if not any(math.isclose(rate_hz, r, rel_tol=1e-12) for r in CONTROL_RATES_HZ):
        raise SidecarError(
            path, f"{rate_hz:g} Hz is not a UR control rate ({RATES_TEXT} Hz)", key="rate_hz"
        )
    if "sample_period_s" in data:
        period = _finite(path, "sample_period_s", data["sample_period_s"], "s")
        if abs(period - 1.0 / rate_hz) > PERIOD_TOLERANCE_S:
            raise SidecarError(
                path, f"{period:.9g} s is not 1 / rate_hz = {1.0 / rate_hz:.9g} s",
                key="sample_period_s",
            )  # fmt: skip
    total = _finite(path, "total_time_s", data["total_time_s"], "s")
    if total <= 0:
        raise SidecarError(path, f"{total:g} s: must be positive", key="total_time_s")
    if "key_times_s" in data:
        _key_times(path, data["key_times_s"], total, 0.5 / rate_hz)
    if isinstance(data.get("ik_branch"), dict):
        _ik_branch(path, data["ik_branch"])
    try:
        limits = Limits.from_json(data["limits"])
    except LimitsFormatError as exc:
        key = f"limits.{exc.key}" if exc.key else "limits"
        raise SidecarError(path, exc.detail, key=key) from None
    try:
        robot.check_joint_limits(
            limits.joint_velocity_rad_s, limits.joint_acceleration_rad_s2,
            velocity_key="limits.joint_velocity_rad_s",
            acceleration_key="limits.joint_acceleration_rad_s2",
        )  # fmt: skip
    except ScenarioError as exc:
        raise SidecarError(path, exc.detail, key=exc.key) from None
    tcp = _numbers(path, data, "tcp_m_rad", 6, "m x3, rad x3") or (0.0,) * 6
    if math.hypot(*tcp[:3]) > MAX_TCP_OFFSET_MM * 1e-3:
        raise SidecarError(path, f"the TCP offset {list(tcp[:3])} m is longer than "
                           f"{MAX_TCP_OFFSET_MM * 1e-3:g} m", key="tcp_m_rad")  # fmt: skip
    payload = _finite(path, "payload_kg", data.get("payload_kg", 0.0), "kg")
    if not 0.0 <= payload <= robot.rated_payload_kg:
        raise SidecarError(path, f"{payload:g} kg is outside 0 .. {robot.rated_payload_kg:g} kg, "
                           f"the {robot.name}'s rated payload", key="payload_kg")  # fmt: skip
    cog = _numbers(path, data, "payload_cog_m", 3, "m") or (0.0, 0.0, 0.0)
    checksum = data.get("calibration_checksum")
    if checksum is not None and not (
        len(checksum) == 8 and all(c in "0123456789abcdef" for c in checksum)
    ):
        raise SidecarError(path, f"{checksum!r} is not 8 lower-case hex digits",
                           key="calibration_checksum")  # fmt: skip
    calibration = _calibration(path, data, robot, checksum)
    world = _world(path, data, robot, tcp)
    return Sidecar(Path(path), robot, rate_hz, total, limits, data, tcp, payload, cog, checksum,
                   calibration, world)  # fmt: skip


def _calibration(
    path: Path | str, data: dict[str, Any], robot: RobotModel, checksum: str | None
) -> ArmCalibration | None:
    """``calibration_deltas``: four lists of 6 numbers, plausible, with ``checksum``."""
    raw = data.get("calibration_deltas")
    if raw is None:
        return None
    key = "calibration_deltas"
    if set(raw) != set(_DELTA_KEYS):
        raise SidecarError(path, f"needs exactly the keys {', '.join(_DELTA_KEYS)}", key=key)
    deltas = {k: _numbers(path, raw, k, 6, k.rsplit("_", 1)[-1]) for k in _DELTA_KEYS}
    if any(v is None for v in deltas.values()):
        raise SidecarError(path, "needs 6 numbers per delta (m, rad), not null", key=key)
    from planner.calibration import ArmCalibration

    cal = ArmCalibration(robot.name, **deltas)  # type: ignore[arg-type]
    try:
        cal.check_plausible()
    except ScenarioError as exc:
        raise SidecarError(path, exc.detail, key=f"{key}.{exc.key}") from None
    if cal.checksum != checksum:
        raise SidecarError(path, f"the deltas' checksum is {cal.checksum}, the sidecar's "
                           f"calibration_checksum {checksum}", key=key)  # fmt: skip
    return cal


def _world(path: Path | str, data: dict[str, Any], robot: RobotModel,
           tcp: tuple[float, ...]) -> World | None:  # fmt: skip
    """The ``collision`` entry: a world for this sidecar's robot and TCP, or None."""
    if "collision" not in data:
        return None
    from planner.geometry import world_from_json
    from planner.link_capsules import link_capsules

    try:
        world = world_from_json(data["collision"])
        link_capsules(world.robot)
    except ScenarioError as exc:
        raise SidecarError(path, exc.detail, key="collision") from None
    if world.robot != robot.name:
        raise SidecarError(path, f"the world is for a {world.robot}, the trajectory for a "
                           f"{robot.name}", key="collision.robot")  # fmt: skip
    if not np.allclose(world.tcp_in_flange, robot.with_tcp(tcp).tcp_in_flange, atol=1e-9):
        raise SidecarError(path, "the world's TCP is not the trajectory's tcp_m_rad",
                           key="collision.tcp_in_flange")  # fmt: skip
    for key in ("clearance_m", "self_clearance_m"):
        v = getattr(world, key)
        if not (math.isfinite(v) and 0.0 <= v <= 1.0):
            raise SidecarError(path, f"{v!r} m is not in 0 .. 1 m", key=f"collision.{key}")
    return world


def _numbers(
    path: Path | str, data: dict[str, Any], key: str, size: int, unit: str
) -> tuple[float, ...] | None:
    """``data[key]``: ``size`` finite numbers, or None when absent."""
    raw = data.get(key)
    if raw is None:
        return None
    if len(raw) != size or any(isinstance(v, bool) or not isinstance(v, _NUMBER) for v in raw):
        raise SidecarError(path, f"needs {size} numbers ({unit})", key=key)
    return tuple(_finite(path, key, v, unit) for v in raw)


def _json_type(value: Any) -> str:
    names = {bool: "boolean", int: "number", float: "number", str: "string", list: "list",
             dict: "object", type(None): "null"}  # fmt: skip
    return names.get(type(value), type(value).__name__)


def _finite(path: Path | str, key: str, value: int | float, unit: str) -> float:
    try:
        out = float(value)
    except OverflowError:  # a JSON integer beyond the float range
        out = math.inf
    if not math.isfinite(out):
        raise SidecarError(path, f"{out} {unit}: must be finite", key=key)
    return out


def _key_times(path: Path | str, raw: list[Any], total_s: float, slack_s: float) -> None:
    previous = 0.0
    for i, v in enumerate(raw):
        key = f"key_times_s[{i}]"
        if isinstance(v, bool) or not isinstance(v, _NUMBER):
            raise SidecarError(path, f"is not a number: {v!r}", key=key)
        t = _finite(path, key, v, "s")
        if t < previous - slack_s or t > total_s + slack_s:
            raise SidecarError(
                path, f"{t:.6g} s is outside {previous:.6g}..{total_s:.6g} s", key=key
            )
        previous = t


def _ik_branch(path: Path | str, raw: dict[str, Any]) -> None:
    index, label = raw.get("index"), raw.get("label")
    if set(raw) != {"index", "label"} or not isinstance(label, str) or isinstance(index, bool) \
            or not isinstance(index, int) or not 0 <= index <= 7:  # fmt: skip
        raise SidecarError(path, 'must be {"index": 0-7, "label": "..."} or null', key="ik_branch")
