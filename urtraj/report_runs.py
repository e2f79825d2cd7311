"""The recording part of the HTML report: for each run, commanded vs planned (and actual),
the setpoint and tracking errors, the period histogram and the events.

The comparison is :func:`drivers.analysis.compare.compare` (the same numbers as
``urtraj compare``); the per-setpoint pairing is :func:`drivers.analysis.compare.align`. Times
are seconds from the first streamed setpoint, so they line up with the plan's time axis.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from drivers.analysis.compare import align, compare, load_run
from drivers.errors import DriverError
from drivers.wire.errors import WireError
from drivers.wire.mcap_records import EVENTS_TOPIC, EventLevel
from planner.robot import RobotModel
from planner.trajectory import Trajectory

from .errors import ReportError
from .plan_figures import JOINT_LABELS
from .report_payload import bars, plot

FloatArray = NDArray[np.float64]

HISTOGRAM_BINS_PER_PERIOD = 16
MAX_HISTOGRAM_BINS = 512
SUMMARY_KEYS = (
    ("planned_setpoints", "planned setpoints", ""),
    ("commanded_setpoints", "commanded", ""),
    ("missing", "missing", ""),
    ("extra_setpoints", "extra", ""),
    ("max_joint_error_rad", "max |commanded - planned|", "rad"),
    ("rms_joint_error_rad", "rms |commanded - planned|", "rad"),
    ("max_tcp_position_error_mm", "max TCP position error", "mm"),
    ("max_tcp_rotation_error_deg", "max TCP rotation error", "deg"),
    ("period_p50_s", "period p50", "s"),
    ("period_p99_s", "period p99", "s"),
    ("period_max_s", "period max", "s"),
    ("tracking_max_error_rad", "tracking max error", "rad"),
    ("tracking_rms_error_rad", "tracking rms error", "rad"),
    ("tracking_lag_s", "tracking lag", "s"),
    ("recording_complete", "recording complete", ""),
)


@dataclass(frozen=True)
class RecordingSource:
    """One recording to show.

    Attributes:
        path: the MCAP file whose ``/commanded/joint_positions`` are compared with the plan.
        name: heading (default: the file's stem).
        window_ns: only what arrived in [start, end] ns (one run of a longer recording).
        client_recording: the run's own recording, whose events are shown too.
    """

    path: Path
    name: str = ""
    window_ns: tuple[int, int] | None = None
    client_recording: Path | None = None

    @property
    def title(self) -> str:
        """The heading of the section."""
        return self.name or self.path.stem


@functools.lru_cache(maxsize=8)
def _event_messages(path: str, _mtime_ns: int, _size: int) -> tuple[tuple[int, int, str, str], ...]:
    """(monotonic ns, level, name, message) of every ``/events`` message of a file (monotonic
    times, the clock of the commands and run windows they are placed among); cached by
    path, modification time and size (the demo shows three windows of one recording)."""
    from drivers.wire.mcap_reader import read_messages  # mcap: only when there is a recording

    try:
        rec = read_messages(path, [EVENTS_TOPIC])
    except (OSError, WireError, ValueError) as exc:
        raise ReportError(f"cannot read {path}: {exc}") from None
    return tuple(
        (
            m.monotonic_ns,
            int(m.message.get("level", 0)),
            str(m.message.get("name", "")),
            str(m.message.get("message", "")),
        )
        for m in rec.messages
    )


def _events(
    path: Path, t0_ns: int, window_ns: tuple[int, int] | None, source: str
) -> list[dict[str, Any]]:
    st = path.stat()
    out = []
    for ns, level, kind, message in _event_messages(str(path), st.st_mtime_ns, st.st_size):
        if window_ns is not None and not window_ns[0] <= ns <= window_ns[1]:
            continue
        try:
            level_name = EventLevel(level).name.lower()
        except ValueError:
            level_name = str(level)
        out.append(
            {
                "t_s": (ns - t0_ns) / 1e9,
                "level": level_name,
                "source": source,
                "kind": kind,
                "message": message,
            }
        )
    return out


def _summary_rows(result: dict[str, Any]) -> list[tuple[str, str]]:
    rows = []
    for key, label, unit in SUMMARY_KEYS:
        if key not in result:
            continue
        v = result[key]
        if v is None:
            text = "-"
        elif isinstance(v, bool) or isinstance(v, int):
            text = str(v)
        elif unit == "s" and key.startswith("period"):
            text = f"{v * 1e3:.3f} ms"
        elif unit == "s":
            text = f"{v:.3f} s"
        else:
            text = f"{v:.3g} {unit}".strip()
        rows.append((label, text))
    return rows


def _histogram(gaps_ms: FloatArray, period_ms: float) -> tuple[FloatArray, FloatArray]:
    width = period_ms / HISTOGRAM_BINS_PER_PERIOD
    top = max(float(np.max(gaps_ms)) if gaps_ms.size else 0.0, 2.0 * period_ms)
    n = min(MAX_HISTOGRAM_BINS, math.ceil(top / width) + 1)
    edges = np.arange(n + 1, dtype=np.float64) * width
    counts, _ = np.histogram(np.minimum(gaps_ms, edges[-1] - 1e-9), bins=edges)
    return edges, np.asarray(counts, dtype=np.float64)


def run_section(
    source: RecordingSource, index: int, trajectory: Trajectory, robot: RobotModel
) -> dict[str, Any]:
    """The report's section of one recording (see the module docstring)."""
    try:
        run = load_run(source.path, source.window_ns)
    except (OSError, DriverError, WireError, ValueError) as exc:
        raise ReportError(f"cannot read {source.path}: {exc}") from None
    period = trajectory.sample_period_s
    planned_q = trajectory.q_rad
    result = compare(
        planned_q,
        run["commands"],
        robot,
        period,
        actual=run["actual"],
        modbus=run["modbus"],
        holds_ns=run["holds"],
        overwritten=run["overwritten"],
    )
    result["recording_complete"] = run["complete"]
    commands = run["commands"]
    cq = np.array([c.q_rad for c in commands], dtype=float).reshape(-1, 6)
    cns = np.array([c.arrival_ns for c in commands], dtype=np.int64)
    t0 = int(cns[0]) if cns.size else 0
    section: dict[str, Any] = {
        "id": f"run{index}",
        "title": source.title,
        "path": str(source.path),
        "summary": _summary_rows(result),
        "joint_plots": [],
        "plots": [],
        "notes": []
        if run["complete"]
        else ["the recording is unfinished (no footer): the writer stopped before closing it"],
    }
    events = _events(
        source.path, t0, source.window_ns, "controller" if source.client_recording else "recording"
    )
    if source.client_recording is not None:
        events += _events(source.client_recording, t0, None, "client")
    section["events"] = sorted(events, key=lambda e: e["t_s"])
    if not cns.size:
        section["notes"].append(
            "no streaming setpoints in this recording (a program run records "
            "its setpoints on the controller side)"
        )
        return section
    t = (cns - t0) / 1e9
    idx = align(planned_q, cq)
    ok = idx >= 0
    planned = np.full_like(cq, np.nan)
    planned[ok] = planned_q[idx[ok]]
    actual = None
    lag = float(result.get("tracking_lag_s") or 0.0)
    if run["actual"] is not None and run["actual"][0].size >= 2:
        order = np.argsort(run["actual"][0], kind="stable")
        a_t = (run["actual"][0][order] - t0) / 1e9
        a_q = run["actual"][1][order]
        inside = (t + lag >= a_t[0]) & (t + lag <= a_t[-1])
        actual = np.stack([np.interp(t + lag, a_t, a_q[:, j]) for j in range(6)], axis=1)
        actual[~inside] = np.nan
    deg = 180.0 / np.pi
    for j in range(6):
        series = [("planned", planned[:, j] * deg), ("commanded", cq[:, j] * deg)]
        styles = ["thick", "line"]
        if actual is not None:
            series.append((f"actual (at +{lag * 1e3:.0f} ms)", actual[:, j] * deg))
            styles.append("dash")
        section["joint_plots"].append(
            plot(
                f"run{index}_q{j + 1}",
                f"{JOINT_LABELS[j]}: planned vs commanded vs actual",
                "deg",
                t,
                series,
                styles=styles,
            )
        )
    err = np.max(np.abs(cq - planned), axis=1)
    worst = int(np.nanargmax(np.where(ok, err, -1.0)))
    text = (
        f"max |commanded - planned| {err[worst]:.3g} rad at t = {t[worst]:.3f} s"
        if ok.any()
        else "no command matched a planned sample"
    )
    if ok.any() and err[worst] == 0:
        text = "every matched setpoint equals its planned sample (0 rad)"
    marker = (
        {
            "series": 0,
            "x": float(t[worst]),
            "y": float(err[worst]),
            "label": f"max {err[worst]:.3g} rad",
            "text": text,
        }
        if ok.any() and err[worst] > 0
        else None
    )
    section["plots"].append(
        plot(
            f"run{index}_err",
            "Setpoint error: max over joints of |commanded - planned|",
            "rad",
            t,
            [("setpoint error", err)],
            marker=marker,
            nonnegative=True,
            subtitle=text,
        )
    )
    if actual is not None:
        track = np.max(np.abs(actual - cq), axis=1)
        section["plots"].append(
            plot(
                f"run{index}_track",
                f"Tracking error: max over joints of "
                f"|actual - commanded| at the best lag ({lag * 1e3:.0f} ms)",
                "rad",
                t,
                [("tracking error", track)],
                nonnegative=True,
            )
        )
    gaps_ms = np.diff(cns) / 1e6
    edges, counts = _histogram(gaps_ms, period * 1e3)
    section["plots"].append(
        bars(
            f"run{index}_period",
            f"Command inter-arrival times ({gaps_ms.size} "
            f"gaps; control period {period * 1e3:g} ms)",
            "count",
            edges,
            counts,
            x_label="inter-arrival [ms]",
            vline=period * 1e3,
        )
    )
    if result["missing"]:
        section["notes"].append(f"{result['missing']} planned setpoints were never commanded")
    return section
