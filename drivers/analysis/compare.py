"""Compare a planned trajectory with what a controller was commanded (and did). Pure functions.

Inputs are arrays and :class:`drivers.wire.mcap_records.CommandRecord` lists; :func:`load_run`
is the only function that reads a file. Which commands count: the streaming ones
(:data:`STREAMING_COMMANDS`: ur_rtde ``servoJ``, URScript ``servoj``, ``register_setpoint``),
never the approach ``moveJ``/``movej``.

Pairing (:mod:`drivers.analysis.pairing`): every planned sample is either matched to one command,
with its error however large, or missing; every other command is extra, with its distance from the
plan. Commands are paired by the sample index they carry when the recording has one (the
drivers' run recordings), else by arrival order, with lost and gained setpoints placed by an
order-preserving alignment; never by the nearest value.

:class:`Thresholds` fails a comparison by default when a planned sample is missing, a command
is extra, a matched error exceeds 1e-6 rad, the recording is incomplete (cut short, no footer)
or holds no streaming setpoint; each of those is loosened only by an explicit field.

Result keys (SI units in the names): ``planned_setpoints``, ``commanded_setpoints``,
``matched_setpoints``, ``missing``, ``extra_setpoints``, ``pairing_key`` (``sample`` or
``order``), ``missing_sample_ranges`` (``[first, last]`` runs of missing samples),
``extras`` (``{"command", "t_s", "distance_rad"}`` each: arrival index, time since the first
command, distance from the plan), ``max_extra_distance_rad`` and ``farthest_extra`` (that
extra, or None), ``max_joint_error_rad`` (with
``max_joint_error_sample`` and ``max_joint_error_joint``, 1-6 as q1-q6),
``rms_joint_error_rad``, ``max_tcp_position_error_mm``, ``max_tcp_rotation_error_deg`` (forward
kinematics of both), ``period_p50_s``, ``period_p99_s``, ``period_max_s`` (command
inter-arrival times), ``control_period_s``, and with recorded actual state
``tracking_max_error_rad``, ``tracking_rms_error_rad`` and ``tracking_lag_s`` (the lag that
fits best), ``holds`` (control periods the controller re-executed the previous servo target for
want of a new one, from the recording's ``hold`` commands; neither missing nor extra; None
without them). Lists hold at most :data:`MAX_LISTED` entries; the counts are always complete.

Setpoint sources (:data:`drivers.wire.mcap_records.SETPOINT_SOURCES`): every recorded command
from the first to the last streaming one, holds included, is classified as ``plan`` (paired
with a planned sample), ``hold`` (the controller re-executed its target), ``extrapolation``
(an extra the program declared as its extrapolation), ``stop_ramp`` (declared by the program
as its deceleration after an underflow: not paired with the plan, neither missing nor extra)
or ``extra`` (any other command that is no planned sample). A program declares sources through
its setpoint-source register (:mod:`urscript.setpoint_source`), which the mock records with
each ``servoj``. Keys: ``source_counts`` (``{source: count}``, complete), ``source_runs``
(consecutive commands of one source in arrival order: ``{"source", "commands", "t_s"}`` plus
``first_sample``/``last_sample`` for plan runs and ``after_sample`` (the last plan sample
commanded before it, None if none) for the others; at most :data:`MAX_LISTED_RUNS`, with
``source_runs_complete``), ``stop_ramps`` (``{"after_sample", "setpoints", "t_s"}`` each) and
``sources_text`` (:func:`sources_text`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from drivers.analysis.pairing import (
    align,
    extra_distances_rad,
    pair_commands,
    recorded_sample_indices,
)
from drivers.wire.mcap_records import (
    OVERWRITTEN_COMMAND,
    SETPOINT_SOURCE_KEY,
    SETPOINT_SOURCES,
    SOURCE_EXTRAPOLATION,
    SOURCE_HOLD,
    SOURCE_PLAN,
    SOURCE_STOP_RAMP,
    CommandRecord,
    RecordingCorruptError,
)
from planner.kinematics import forward_kinematics
from planner.robot import RobotModel

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

STREAMING_COMMANDS = frozenset({"servoJ", "servoj", "register_setpoint"})
HOLD_COMMAND = "hold"
"""What the mock records for a control period of a servo stream without a new target."""
DEFAULT_MAX_JOINT_ERROR_RAD = 1e-6
"""Largest error of a matched setpoint a comparison accepts unless told otherwise, rad."""
MAX_LISTED = 20
"""Longest ``missing_sample_ranges`` / ``extras`` list in a result (counts stay complete)."""
MAX_LISTED_RUNS = 200
"""Longest ``source_runs`` list in a result (``source_counts`` stays complete)."""
_OVERWRITE_LOOKBACK = 8
"""How many commands before an ``overwritten`` marker's time are searched for its target."""
SOURCE_EXTRA = "extra"
"""The class of a command that is no planned sample and no declared invention."""
MAX_TRACKING_LAG_S = 0.3
MAX_TIME_NS = 2**63 - 1
"""Latest arrival or log time :func:`load_run` accepts, ns (int64; a monotonic clock reading)."""
JOINTS_TOPIC = "/robot/joint_states"
MODBUS_TOPIC = "/modbus/joint_positions"

__all__ = ["STREAMING_COMMANDS", "Thresholds", "align", "compare", "load_run",
           "one_tick_extrapolation_rad", "sources_text", "split_stop_ramp",
           "streaming_commands", "tracking"]  # fmt: skip


def _check_count(name: str, value: int | None) -> None:
    if value is not None and (isinstance(value, bool) or not isinstance(value, int) or value < 0):
        raise ValueError(f"{name} must be a non-negative whole number, got {value!r}")


@dataclass(frozen=True)
class Thresholds:
    """What a comparison must meet. The defaults fail anything short of an exact, whole run.

    Attributes:
        max_joint_error_rad: on ``max_joint_error_rad`` (None: not checked).
        max_period_p99_error_s: on |period_p99_s - control_period_s| (None: not checked).
        max_missing: on ``missing``, planned samples never commanded (None: not checked).
        max_extra: on ``extra_setpoints``, commands that are no planned sample (None: any).
        max_extra_distance_rad: on ``max_extra_distance_rad``; None: held to
            ``max_joint_error_rad``, so an allowed extra must repeat a planned neighbour.
        allow_incomplete: compare a recording without footer (cut short) as far as it goes.

    A recording with no streaming setpoint always fails: there is nothing to compare.
    """

    max_joint_error_rad: float | None = DEFAULT_MAX_JOINT_ERROR_RAD
    max_period_p99_error_s: float | None = None
    max_missing: int | None = 0
    max_extra: int | None = 0
    max_extra_distance_rad: float | None = None
    allow_incomplete: bool = False

    def __post_init__(self) -> None:
        for name in ("max_joint_error_rad", "max_period_p99_error_s", "max_extra_distance_rad"):
            v = getattr(self, name)
            if v is not None and not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be a non-negative number, got {v!r}")
        _check_count("max_missing", self.max_missing)
        _check_count("max_extra", self.max_extra)

    @property
    def extra_distance_limit_rad(self) -> float | None:
        """How far an allowed extra may lie from the plan, rad (None: not checked)."""
        if self.max_extra_distance_rad is not None:
            return self.max_extra_distance_rad
        return self.max_joint_error_rad

    def failures(self, result: Mapping[str, Any]) -> list[str]:
        """One line per threshold ``result`` misses (empty: all met)."""
        return [line for _, line in self.failed_checks(result)]

    def failed_checks(self, result: Mapping[str, Any]) -> list[tuple[str, str]]:
        """``(check, line)`` per miss; check is one of ``empty``, ``incomplete``, ``missing``,
        ``joint_error``, ``extra``, ``extra_distance``, ``period``."""
        out: list[tuple[str, str]] = []
        incomplete = result.get("recording_complete") is False
        damage = result.get("recording_damage") or "no footer"
        if result["commanded_setpoints"] == 0:
            cut = f"; the recording is incomplete: {damage}" if incomplete else ""
            names = ", ".join(sorted(STREAMING_COMMANDS))
            return [("empty", f"no streaming setpoint ({names}) was recorded{cut}")]
        if incomplete and not self.allow_incomplete:
            out.append(("incomplete", f"the recording is incomplete: {damage}"))
        n, missing = result["planned_setpoints"], result["missing"]
        if self.max_missing is not None and missing > self.max_missing:
            ranges = result.get("missing_sample_ranges") or []
            where = ", ".join(f"{a}" if a == b else f"{a}-{b}" for a, b in ranges[:3])
            more = ", ..." if len(ranges) > 3 else ""
            line = (f"{missing} of {n} planned setpoints were not commanded (samples "
                    f"{where}{more}; at most {self.max_missing} allowed)")  # fmt: skip
            out.append(("missing", line))
        err = result.get("max_joint_error_rad")
        if self.max_joint_error_rad is not None:
            if err is None:
                out.append(("joint_error", "no command could be paired with a planned sample"))
            elif not err <= self.max_joint_error_rad:
                at = ""
                if result.get("max_joint_error_sample") is not None:
                    at = (f" (sample {result['max_joint_error_sample']}, "
                          f"q{result['max_joint_error_joint']})")  # fmt: skip
                out.append(("joint_error", f"max joint error {err:.6g} rad{at} exceeds "
                            f"{self.max_joint_error_rad:g} rad"))  # fmt: skip
        extra = result.get("extra_setpoints", 0)
        far = result.get("max_extra_distance_rad")
        if self.max_extra is not None and extra > self.max_extra:
            first = (result.get("extras") or [{}])[0]
            when = f", the first at t = {first['t_s']:.3f} s" if "t_s" in first else ""
            out.append(("extra", f"{extra} commands were no planned setpoint (up to "
                        f"{far:.3g} rad from the plan{when}; at most {self.max_extra} "
                        "allowed)"))  # fmt: skip
        limit = self.extra_distance_limit_rad
        if extra and limit is not None and far is not None and not far <= limit:
            worst = result.get("farthest_extra") or {}
            at = f" (command {worst['command']}, t = {worst['t_s']:.3f} s)" if worst else ""
            out.append(("extra_distance", f"an extra command lies {far:.6g} rad from the plan"
                        f"{at}, more than {limit:g} rad"))  # fmt: skip
        p99 = result.get("period_p99_s")
        if self.max_period_p99_error_s is not None:
            dev = None if p99 is None else abs(p99 - result["control_period_s"])
            if dev is None or dev > self.max_period_p99_error_s:
                out.append(("period", f"period p99 {p99} s is off the control period "
                            f"{result['control_period_s']:g} s by more than "
                            f"{self.max_period_p99_error_s:g} s"))  # fmt: skip
        return out


def one_tick_extrapolation_rad(planned_q: FloatArray) -> float:
    """Farthest a one-tick constant-velocity extrapolation of the plan lies from it, rad.

    ``planned_q`` (N, 6). For every sample k >= 1, ``q_k + (q_k - q_{k-1})`` (what the
    register program commands when a setpoint is late) is measured like an extra command
    (:func:`drivers.analysis.pairing.extra_distances_rad`): from the nearer of ``q_k`` and
    ``q_{k+1}`` (``q_k`` alone after the last sample). Inside the plan that is its second
    difference.
    """
    q = np.asarray(planned_q, dtype=float)
    if q.shape[0] < 2:
        return 0.0
    ahead = 2 * q[1:] - q[:-1]  # extrapolated from samples 1 .. N-1
    d_here = np.max(np.abs(ahead - q[1:]), axis=1)
    d_next = np.max(np.abs(ahead[:-1] - q[2:]), axis=1)
    d = np.concatenate((np.minimum(d_here[:-1], d_next), d_here[-1:]))
    return float(np.max(d))


def streaming_commands(
    commands: Sequence[CommandRecord], window_ns: tuple[int, int] | None = None
) -> list[CommandRecord]:
    """The streaming setpoints among ``commands`` (arrival within ``window_ns`` if given)."""
    out = [c for c in commands if c.command in STREAMING_COMMANDS]
    if window_ns is not None:
        lo, hi = window_ns
        out = [c for c in out if lo <= c.arrival_ns <= hi]
    return out


def declared_source(command: CommandRecord) -> str:
    """The source ``command``'s recording declares (``""``: none)."""
    return str(command.extra.get(SETPOINT_SOURCE_KEY, "")) if command.extra else ""


def split_stop_ramp(
    commands: Sequence[CommandRecord],
) -> tuple[list[CommandRecord], list[CommandRecord]]:
    """``commands`` split into those compared with the plan and the declared stop-ramp ones
    (each list in the given order)."""
    ramp = [declared_source(c) == SOURCE_STOP_RAMP for c in commands]
    return ([c for c, r in zip(commands, ramp, strict=True) if not r],
            [c for c, r in zip(commands, ramp, strict=True) if r])  # fmt: skip


_SOURCE_NAMES = (*SETPOINT_SOURCES, SOURCE_EXTRA)
_SOURCE_CODE = {name: i for i, name in enumerate(_SOURCE_NAMES)}


def _source_timeline(command_kinds: IntArray, sample_of: IntArray, cns: IntArray,
                     holds_ns: IntArray,
                     t0: int) -> tuple[dict[str, int], list[dict[str, Any]], bool]:  # fmt: skip
    """Counts and runs of the classified commands (``command_kinds``: :data:`_SOURCE_CODE`
    values; arrival times ``cns`` ns, paired samples ``sample_of``, -1: none) merged with the
    holds between the first and the last command; runs are listed up to
    :data:`MAX_LISTED_RUNS` (False: more were left off)."""
    names, code = _SOURCE_NAMES, _SOURCE_CODE
    h = np.asarray(holds_ns, dtype=np.int64)
    h = h[(h >= cns.min()) & (h <= cns.max())] if cns.size else h[:0]
    times = np.concatenate((cns, h))
    kinds = np.concatenate((command_kinds, np.full(h.size, code[SOURCE_HOLD], dtype=np.int64)))
    samples = np.concatenate((sample_of, np.full(h.size, -1, dtype=np.int64)))
    order = np.argsort(times, kind="stable")
    times, kinds, samples = times[order], kinds[order], samples[order]
    counts = dict(zip(names, np.bincount(kinds, minlength=len(names)).tolist(), strict=True))
    if kinds.size == 0:
        return counts, [], True
    starts = np.concatenate(([0], np.flatnonzero(np.diff(kinds) != 0) + 1))
    ends = np.concatenate((starts[1:], [kinds.size]))
    is_plan = kinds == code[SOURCE_PLAN]
    # index of the latest plan command at or before each position (-1: none yet)
    last_plan = np.maximum.accumulate(np.where(is_plan, np.arange(kinds.size), -1))
    runs: list[dict[str, Any]] = []
    for a, b in zip(starts[:MAX_LISTED_RUNS], ends[:MAX_LISTED_RUNS], strict=True):
        run: dict[str, Any] = {"source": names[int(kinds[a])], "commands": int(b - a),
                               "t_s": (int(times[a]) - t0) / 1e9}  # fmt: skip
        if is_plan[a]:
            run.update(first_sample=int(samples[a]), last_sample=int(samples[b - 1]))
        else:
            before = int(last_plan[a])
            run["after_sample"] = int(samples[before]) if before >= 0 else None
        runs.append(run)
    return counts, runs, starts.size <= MAX_LISTED_RUNS


def _overwritten_commands(all_ns: IntArray, all_q: FloatArray,
                          overwritten: tuple[IntArray, FloatArray]) -> IntArray:  # fmt: skip
    """Indices (unique, ascending) of the commands (arrival-sorted ``all_ns`` (M,), ``all_q``
    (M, 6)) that the ``overwritten`` markers (ns (W,), q (W, 6)) name: for each, the last
    command received before the marker's time (the replacing setpoint's arrival) with the
    marker's target."""
    w_ns = np.asarray(overwritten[0], dtype=np.int64)
    w_q = np.asarray(overwritten[1], dtype=float).reshape(-1, 6)
    if w_ns.size == 0 or all_ns.size == 0:
        return np.zeros(0, dtype=np.int64)
    # candidates: the commands received up to the marker's time, from the one before the newest
    # back (packages read in one go share an arrival time), the newest (the replacing setpoint
    # itself, which holds the lost target only when both are equal) last
    last = np.searchsorted(all_ns, w_ns, side="right") - 1
    found = np.full(w_ns.size, -1, dtype=np.int64)
    for back in (*range(1, _OVERWRITE_LOOKBACK + 1), 0):
        j = last - back
        todo = (found < 0) & (j >= 0)
        hit = np.zeros(w_ns.size, dtype=bool)
        hit[todo] = np.all(all_q[j[todo]] == w_q[todo], axis=1)
        found[hit] = j[hit]
    return np.unique(found[found >= 0]).astype(np.int64)


def sources_text(result: Mapping[str, Any]) -> str:
    """One line naming how many commands each source gave, e.g. ``setpoints: 412 plan
    samples, 0 holds, 0 extrapolations, 0 other extras; stop ramp (37 setpoints) after sample
    411``."""
    c = result.get("source_counts") or {}
    line = (f"setpoints: {c.get(SOURCE_PLAN, 0)} plan samples, {c.get(SOURCE_HOLD, 0)} holds, "
            f"{c.get(SOURCE_EXTRAPOLATION, 0)} extrapolations, {c.get(SOURCE_EXTRA, 0)} other "
            "extras")  # fmt: skip
    for ramp in result.get("stop_ramps") or []:
        after = ramp["after_sample"]
        line += f"; stop ramp ({ramp['setpoints']} setpoints) " + (
            f"after sample {after}" if after is not None else "before any plan sample"
        )
    if c.get(SOURCE_STOP_RAMP, 0) == 0:
        line += ", no stop ramp"
    if result.get("overwritten") is not None:
        line += (
            f"; {result['overwritten']} received but overwritten before the controller "
            "executed them"
        )
    return line


def count_holds(holds_ns: IntArray, command_ns: IntArray) -> int:
    """Holds (times ``holds_ns``, ns) from the first to the last of ``command_ns`` (ns): the
    stream's stalls, not the rest after its last setpoint."""
    h = np.asarray(holds_ns, dtype=np.int64)
    if command_ns.size == 0 or h.size == 0:
        return 0
    return int(np.count_nonzero((h >= command_ns.min()) & (h <= command_ns.max())))


def _ranges(indices: IntArray) -> list[list[int]]:
    """``[first, last]`` runs of consecutive values in ascending ``indices``."""
    if indices.size == 0:
        return []
    breaks = np.flatnonzero(np.diff(indices) != 1)
    firsts = np.concatenate(([indices[0]], indices[breaks + 1]))
    lasts = np.concatenate((indices[breaks], [indices[-1]]))
    return [[int(a), int(b)] for a, b in zip(firsts, lasts, strict=True)]


def _rotation_angle_deg(r_a: FloatArray, r_b: FloatArray) -> FloatArray:
    """Angle between rotation matrices, degrees, from the chord ``||R_a - R_b||_F``."""
    chord = np.linalg.norm(r_a - r_b, axis=(-2, -1)) / (2.0 * math.sqrt(2.0))
    return np.asarray(np.degrees(2.0 * np.arcsin(np.clip(chord, 0.0, 1.0))), dtype=float)


def _percentiles(values: FloatArray) -> tuple[float | None, float | None, float | None]:
    if values.size == 0:
        return None, None, None
    p50, p99 = np.percentile(values, [50, 99])
    return float(p50), float(p99), float(np.max(values))


def tracking(commanded_q: FloatArray, commanded_ns: IntArray, actual_ns: IntArray,
             actual_q: FloatArray, control_period_s: float) -> dict[str, float] | None:  # fmt: skip
    """Error of the actual joints against the commanded ones at the lag that fits best."""
    if actual_q.shape[0] < 2 or commanded_q.shape[0] < 2:
        return None
    order = np.argsort(actual_ns, kind="stable")
    a_ns, a_q = actual_ns[order], actual_q[order]
    best: tuple[float, float, int] | None = None
    max_lag = int(MAX_TRACKING_LAG_S / control_period_s)
    for lag in range(max_lag + 1):
        shifted = commanded_ns + int(round(lag * control_period_s * 1e9))
        idx = np.searchsorted(a_ns, shifted, side="right") - 1
        ok = (idx >= 0) & (shifted <= a_ns[-1])
        if not np.any(ok):
            continue
        err = np.abs(a_q[idx[ok]] - commanded_q[ok])
        rms = float(np.sqrt(np.mean(err**2)))
        if best is None or rms < best[1]:
            best = (float(np.max(err)), rms, lag)
    if best is None:
        return None
    return {"tracking_max_error_rad": best[0], "tracking_rms_error_rad": best[1],
            "tracking_lag_s": best[2] * control_period_s}  # fmt: skip


def compare(
    planned_q: FloatArray, commands: Sequence[CommandRecord], robot: RobotModel,
    control_period_s: float, *, actual: tuple[IntArray, FloatArray] | None = None,
    modbus: tuple[IntArray, FloatArray] | None = None, holds_ns: IntArray | None = None,
    overwritten: tuple[IntArray, FloatArray] | None = None,
) -> dict[str, Any]:  # fmt: skip
    """The comparison (see the module docstring) of ``planned_q`` (N, 6) rad with ``commands``.

    ``commands`` are taken in arrival order (sorted by ``arrival_ns``, stably).
    ``actual``: (times ns (K,), actual_q (K, 6) rad); ``modbus``: the same from Modbus.
    ``holds_ns``: times (ns, (H,)) of the controller's ``hold`` commands (a control period
    that got no new servo target); ``holds`` counts those from the first to the last streaming
    command (a hold is neither missing nor extra), None when not given.
    ``overwritten``: (times ns (W,), targets (W, 6) rad) of the controller's ``overwritten``
    commands: a setpoint received and replaced by the next before any tick executed it. The
    command each names (the one received just before that time with that target) is taken as
    never executed: its sample is missing unless commanded again; ``overwritten`` counts them
    (None when not given).
    """
    planned_q = np.asarray(planned_q, dtype=float)
    n = planned_q.shape[0]
    all_ns = np.array([c.arrival_ns for c in commands], dtype=np.int64)
    order = np.argsort(all_ns, kind="stable")
    everything = [commands[j] for j in order]
    all_ns = all_ns[order]
    all_q = np.array([c.q_rad for c in everything], dtype=float).reshape(-1, 6)
    n_overwritten: int | None = None
    if overwritten is not None:
        lost = _overwritten_commands(all_ns, all_q, overwritten)
        n_overwritten = int(lost.size)
        keep = np.ones(len(everything), dtype=bool)
        keep[lost] = False
        everything = [c for c, k in zip(everything, keep, strict=True) if k]
        all_ns, all_q = all_ns[keep], all_q[keep]
    declared = np.array([declared_source(c) for c in everything], dtype=object)
    is_ramp = np.asarray(declared == SOURCE_STOP_RAMP, dtype=bool).reshape(-1)
    commands = [c for c, r in zip(everything, is_ramp, strict=True) if not r]
    cns, cq = all_ns[~is_ramp], all_q[~is_ramp]
    pairing = pair_commands(planned_q, cq, recorded_sample_indices([c.extra for c in commands]))
    idx = pairing.sample_of_command
    matched = pairing.matched
    missing = pairing.missing_samples
    extra_at = np.flatnonzero(~matched)
    extra_d = extra_distances_rad(planned_q, cq, pairing)
    t0 = int(all_ns[0]) if all_ns.size else 0
    kinds = np.full(len(everything), _SOURCE_CODE[SOURCE_STOP_RAMP], dtype=np.int64)
    declared_extrapolation = np.asarray(declared[~is_ramp] == SOURCE_EXTRAPOLATION, dtype=bool)
    kinds[~is_ramp] = np.where(matched, _SOURCE_CODE[SOURCE_PLAN],
                               np.where(declared_extrapolation, _SOURCE_CODE[SOURCE_EXTRAPOLATION],
                                        _SOURCE_CODE[SOURCE_EXTRA]))  # fmt: skip
    sample_of = np.full(len(everything), -1, dtype=np.int64)
    sample_of[~is_ramp] = np.where(matched, idx, -1)
    counts, runs, runs_complete = _source_timeline(
        kinds, sample_of, all_ns, np.zeros(0, np.int64) if holds_ns is None else holds_ns, t0
    )
    result: dict[str, Any] = {
        "planned_setpoints": int(n), "commanded_setpoints": int(cq.shape[0]),
        "matched_setpoints": int(np.count_nonzero(matched)), "missing": int(missing.size),
        "extra_setpoints": int(extra_at.size), "pairing_key": pairing.key,
        "missing_sample_ranges": _ranges(missing)[:MAX_LISTED],
        "extras": [{"command": int(i), "t_s": (int(cns[i]) - t0) / 1e9,
                    "distance_rad": float(d)}
                   for i, d in zip(extra_at[:MAX_LISTED], extra_d[:MAX_LISTED], strict=True)],
        "max_extra_distance_rad": float(np.max(extra_d)) if extra_d.size else None,
        "farthest_extra": None,
        "control_period_s": float(control_period_s),
        "holds": None if holds_ns is None else count_holds(holds_ns, all_ns),
        "overwritten": n_overwritten,
        "source_counts": counts, "source_runs": runs, "source_runs_complete": runs_complete,
        "stop_ramps": [{"after_sample": r["after_sample"], "setpoints": r["commands"],
                        "t_s": r["t_s"]} for r in runs if r["source"] == SOURCE_STOP_RAMP],
    }  # fmt: skip
    result["sources_text"] = sources_text(result)
    if extra_d.size:
        j = int(np.argmax(extra_d))
        result["farthest_extra"] = {"command": int(extra_at[j]),
                                    "t_s": (int(cns[extra_at[j]]) - t0) / 1e9,
                                    "distance_rad": float(extra_d[j])}  # fmt: skip
    if np.any(matched):
        c, p = cq[matched], planned_q[idx[matched]]
        err = np.abs(c - p)
        err = np.where(np.isfinite(err), err, np.inf)
        worst = np.unravel_index(int(np.argmax(err)), err.shape)
        tc, tp = forward_kinematics(robot, np.nan_to_num(c)), forward_kinematics(robot, p)
        pos_mm = np.linalg.norm(tc[:, :3, 3] - tp[:, :3, 3], axis=1) * 1e3
        rot_deg = _rotation_angle_deg(tc[:, :3, :3], tp[:, :3, :3])
        result.update(max_joint_error_rad=float(np.max(err)),
                      max_joint_error_sample=int(idx[matched][worst[0]]),
                      max_joint_error_joint=int(worst[1]) + 1,
                      rms_joint_error_rad=float(np.sqrt(np.mean(err**2))),
                      max_tcp_position_error_mm=float(np.max(pos_mm)),
                      max_tcp_rotation_error_deg=float(np.max(rot_deg)))  # fmt: skip
    else:
        result.update(max_joint_error_rad=None, max_joint_error_sample=None,
                      max_joint_error_joint=None, rms_joint_error_rad=None,
                      max_tcp_position_error_mm=None, max_tcp_rotation_error_deg=None)  # fmt: skip
    p50, p99, pmax = _percentiles(np.diff(all_ns) / 1e9)
    result.update(period_p50_s=p50, period_p99_s=p99, period_max_s=pmax)
    if actual is not None and all_q.shape[0]:
        track = tracking(all_q, all_ns, actual[0], actual[1], control_period_s)
        if track is not None:
            result.update(track)
    if modbus is not None and actual is not None and modbus[0].size and actual[0].size:
        order_a = np.argsort(actual[0], kind="stable")
        a_ns, a_q = actual[0][order_a], actual[1][order_a]
        inside = (modbus[0] >= a_ns[0]) & (modbus[0] <= a_ns[-1])
        result["modbus_samples"] = int(np.count_nonzero(inside))
        if np.any(inside):
            m_ns, m_q = modbus[0][inside], modbus[1][inside]
            j = np.clip(np.searchsorted(a_ns, m_ns), 0, a_ns.size - 1)
            # Modbus and RTDE are read at different instants: compare with the nearer neighbour
            err_m = np.minimum(np.abs(m_q - a_q[j]), np.abs(m_q - a_q[np.maximum(j - 1, 0)]))
            result["modbus_vs_rtde_max_joint_error_rad"] = float(np.max(err_m))
    return result


def load_run(path: str | Path, window_ns: tuple[int, int] | None = None) -> dict[str, Any]:
    """Streaming commands, actual state and Modbus samples of a recording (within a window).

    Returns ``{"commands", "holds" (ns of the controller's ``hold`` commands, (H,)),
    "overwritten" ((ns (W,), q (W, 6)) of its ``overwritten`` commands),
    "actual", "modbus", "metadata", "complete", "damage",
    "file_bytes", "readable_bytes"}`` (actual/modbus are ``(ns, q)`` arrays or None; damage is
    :attr:`drivers.wire.mcap_reader.Recording.damage`). Raises
    :class:`~drivers.wire.mcap_records.RecordingError` for a file that is not a readable recording
    (bad magic, a corrupt record, a message that is not what its topic holds).
    """
    from drivers.wire.mcap_reader import command_from_message, read_messages
    from drivers.wire.mcap_records import COMMANDS_TOPIC

    path = Path(path)
    rec = read_messages(path, [COMMANDS_TOPIC, JOINTS_TOPIC, MODBUS_TOPIC])
    try:
        recorded = [command_from_message(m.message) for m in rec.on_topic(COMMANDS_TOPIC)]
    except ValueError as exc:
        raise RecordingCorruptError(f"bad message on {COMMANDS_TOPIC}: {exc}", path=path) from None
    commands = streaming_commands(recorded, window_ns)

    def inside(c: CommandRecord) -> bool:
        return window_ns is None or window_ns[0] <= c.arrival_ns <= window_ns[1]

    holds = np.array([c.arrival_ns for c in recorded if c.command == HOLD_COMMAND and inside(c)],
                     dtype=np.int64)  # fmt: skip
    lost = [c for c in recorded if c.command == OVERWRITTEN_COMMAND and inside(c)]
    overwritten = (np.array([c.arrival_ns for c in lost], dtype=np.int64),
                   np.array([c.q_rad for c in lost], dtype=float).reshape(-1, 6))  # fmt: skip
    late = [c.arrival_ns for c in commands if c.arrival_ns > MAX_TIME_NS]
    late += [m.monotonic_ns for m in rec.messages if m.monotonic_ns > MAX_TIME_NS]
    if late:
        raise RecordingCorruptError(f"time {late[0]} ns is no monotonic clock reading (over "
                                    f"{MAX_TIME_NS} ns)", path=path)  # fmt: skip

    def series(topic: str, key: str) -> tuple[IntArray, FloatArray] | None:
        msgs = rec.on_topic(topic)
        if window_ns is not None:
            msgs = [m for m in msgs if window_ns[0] <= m.monotonic_ns <= window_ns[1]]
        if not msgs:
            return None
        ns = np.array([m.monotonic_ns for m in msgs], dtype=np.int64)
        try:
            q = np.array([m.message[key] for m in msgs], dtype=float)
        except (KeyError, TypeError, ValueError) as exc:
            raise RecordingCorruptError(f"bad message on {topic}: {exc!r}", path=path) from None
        if q.shape != (ns.size, 6):
            raise RecordingCorruptError(f"{topic}: {key} is not 6 joint values", path=path)
        return ns, q

    return {"commands": commands, "holds": holds, "overwritten": overwritten,
            "actual": series(JOINTS_TOPIC, "actual_q_rad"),
            "modbus": series(MODBUS_TOPIC, "q_rad"), "metadata": dict(rec.metadata),
            "complete": rec.complete, "damage": rec.damage, "file_bytes": rec.file_bytes,
            "readable_bytes": rec.readable_bytes}  # fmt: skip
