"""Data shared by the MCAP recorder and reader: topics, errors, the command record, conversions.

Times are integer nanoseconds; joint angles are radians. JSON has no literal for non-finite
floats, so :func:`encode_joint_value` writes them as the strings ``"NaN"``, ``"Infinity"`` and
``"-Infinity"`` and :func:`decode_joint_value` reads them back; finite floats are written with
``repr`` and so come back bit-identical.
"""

from __future__ import annotations

import errno
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from enum import IntEnum
from pathlib import Path
from typing import Any

from drivers.wire.errors import WireError

COMMANDS_TOPIC = "/commanded/joint_positions"
JOINT_STATES_TOPIC = "/robot/joint_states"
TCP_POSE_TOPIC = "/robot/tcp_pose"
TF_TOPIC = "/tf"
EVENTS_TOPIC = "/events"
BASE_FRAME = "base"
TOOL_FRAME = "tool0"
RECORDING_METADATA_NAME = "urtraj.recording"
CLOCK_METADATA_NAME = "urtraj.clock"
"""Metadata record naming the file's time base: ``log_time`` ``unix_epoch_ns`` and the
``monotonic_to_unix_offset_ns`` the writer added to every monotonic time."""
MONOTONIC_FIELD = "monotonic_ns"
"""The JSON field in which every message keeps its monotonic time (ns)."""

COMMAND_FIELDS = frozenset(
    {"timestamp", "command", "q_rad", "arrival_ns", "source", MONOTONIC_FIELD}
)
_NON_FINITE = {"NaN": math.nan, "Infinity": math.inf, "-Infinity": -math.inf}


class RecordingError(WireError):
    """Base class of the errors raised while writing or reading a recording."""


class RecordingClosedError(RecordingError):
    """A write was attempted after :meth:`McapRecorder.close`."""

    def __init__(self, path: Path) -> None:
        self.path = path
        super().__init__(f"recording {path} is closed")


class RecordingWriteError(RecordingError):
    """The file could not be written (disk full, I/O error): the recording has stopped.

    What was written before the failure stays readable: the file is cut back to the end of the
    last complete flush and closed without a footer (readers report ``complete=False``).

    Attributes:
        path: the file. errno: the OS error number (``errno.ENOSPC`` for a full disk).
        reason: ``"disk full"`` or the OS error text. kept_bytes: the file's size afterwards.
    """

    def __init__(self, path: Path, error: OSError, kept_bytes: int) -> None:
        self.path = path
        self.errno = error.errno
        self.reason = "disk full" if error.errno == errno.ENOSPC else (error.strerror or str(error))
        self.kept_bytes = kept_bytes
        super().__init__(
            f"recording failed: {self.reason} ({path}: {kept_bytes} bytes kept, readable)"
        )


class SchemaConflictError(RecordingError):
    """A topic was used with two schemas, or a schema name is unknown and none was given."""

    def __init__(self, message: str, *, topic: str, schema_name: str) -> None:
        self.topic = topic
        self.schema_name = schema_name
        super().__init__(message)


class RecordingCorruptError(RecordingError):
    """A complete record of a recording failed its CRC or could not be decoded.

    Attributes:
        path: the file. offset: byte offset of the bad record (-1 if unknown).
    """

    def __init__(self, message: str, *, path: Path, offset: int = -1) -> None:
        self.path = path
        self.offset = offset
        super().__init__(f"{path}: {message}")


class EventLevel(IntEnum):
    """``foxglove.Log`` levels used on ``/events``."""

    UNKNOWN = 0
    DEBUG = 1
    INFO = 2
    WARNING = 3
    ERROR = 4
    FATAL = 5


SETPOINT_SOURCE_KEY = "setpoint_source"
"""Key of a command's ``extra`` naming where its target came from (the mock records it for a
program that declares its setpoint sources, :mod:`urscript.setpoint_source`)."""
SOURCE_PLAN = "plan"
"""A sample of the plan."""
SOURCE_HOLD = "hold"
"""The controller executed the previous target again: no new one arrived (recorded by the mock
as a ``hold`` command)."""
SOURCE_EXTRAPOLATION = "extrapolation"
"""The program extrapolated its last target over a late setpoint."""
SOURCE_STOP_RAMP = "stop_ramp"
"""The program decelerated the arm to rest after its buffer ran empty."""
SETPOINT_SOURCES = (SOURCE_PLAN, SOURCE_HOLD, SOURCE_EXTRAPOLATION, SOURCE_STOP_RAMP)
OVERWRITTEN_COMMAND = "overwritten"
"""What the mock records when a servo setpoint is replaced before any tick executed it: the lost
target, at the arrival of the setpoint that replaced it (the setpoint's own record stays, it was
received; a comparison takes it as never executed)."""
"""Every source of a commanded setpoint, in report order."""


@dataclass(frozen=True)
class CommandRecord:
    """One commanded setpoint read back from ``/commanded/joint_positions``.

    ``q_rad``: 6 joint angles in radians, bit-identical to what was recorded.
    ``arrival_ns``: monotonic arrival time in ns. ``extra``: the optional fields
    (``t``, ``lookahead_time``, ``gain``, ``sequence`` ...).
    """

    command: str
    q_rad: tuple[float, ...]
    arrival_ns: int
    source: str = ""
    extra: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not isinstance(self.command, str) or not self.command:
            raise ValueError(f"command must be a non-empty string, got {self.command!r}")
        if len(self.q_rad) != 6 or not all(isinstance(v, float) for v in self.q_rad):
            raise ValueError(f"q_rad must be 6 floats, got {self.q_rad!r}")
        check_time_ns("arrival_ns", self.arrival_ns)


def timestamp_from_ns(time_ns: int) -> dict[str, int]:
    """Foxglove ``time`` object ``{sec, nsec}`` for ``time_ns`` nanoseconds (>= 0)."""
    return {"sec": time_ns // 1_000_000_000, "nsec": time_ns % 1_000_000_000}


def encode_joint_value(value: float) -> float | str:
    """A float as JSON-safe value: itself when finite, else ``"NaN"``/``"Infinity"``/..."""
    if math.isfinite(value):
        return value
    if math.isnan(value):
        return "NaN"
    return "Infinity" if value > 0 else "-Infinity"


def decode_joint_value(value: float | int | str) -> float:
    """Inverse of :func:`encode_joint_value`."""
    if isinstance(value, str):
        if value not in _NON_FINITE:
            raise ValueError(f"not a joint value: {value!r}")
        return _NON_FINITE[value]
    return float(value)


def check_time_ns(name: str, value: int) -> None:
    """Raise ValueError unless ``value`` is an MCAP time: an int in [0, 2**64) ns."""
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value < 2**64:
        raise ValueError(f"{name} must be an integer number of ns in [0, 2**64), got {value!r}")


def rotvec_to_quaternion_xyzw(rotvec: Sequence[float]) -> tuple[float, float, float, float]:
    """Unit quaternion ``(x, y, z, w)`` of a rotation vector (axis * angle, radians)."""
    rx, ry, rz = (float(v) for v in rotvec)
    theta = math.sqrt(rx * rx + ry * ry + rz * rz)
    if theta < 1e-8:  # Taylor series of sin(theta/2)/theta and cos(theta/2)
        s, w = 0.5 - theta * theta / 48.0, 1.0 - theta * theta / 8.0
    else:
        s, w = math.sin(0.5 * theta) / theta, math.cos(0.5 * theta)
    return (rx * s, ry * s, rz * s, w)


def six_floats(name: str, values: Sequence[float], *, finite: bool) -> tuple[float, ...]:
    """``values`` as a 6-tuple of floats; ValueError if not 6 (or not finite when asked)."""
    out = tuple(float(v) for v in values)
    if len(out) != 6:
        raise ValueError(f"{name} must hold 6 values, got {len(out)}")
    if finite and not all(math.isfinite(v) for v in out):
        raise ValueError(f"{name} must be finite, got {out!r}")
    return out
