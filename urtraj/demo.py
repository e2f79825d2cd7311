"""The demo: plan the paper scenario and run it all three ways against the mock.

:func:`run_demo` is the library function behind ``urtraj demo`` (and what the tests call).

Steps: plan ``paper`` (``DIR/paper.csv`` + sidecar), export the servoj program
(``DIR/paper_servoj.script``), start the mock (:mod:`mocks.launcher`) on a free
127.0.0.N with the standard UR ports and ``--record DIR/mock.mcap``, run ``servoj``,
``registers`` and ``program`` one after the other (each with its own recording
``DIR/<way>.mcap`` and the Modbus cross-check), stop the mock, then compare each run's window of
the mock's recording (what the controller received) with the plan: ``DIR/<way>.compare.json``
(plus, under ``client``, the send periods and the Modbus cross-check of the run's recording),
figures in ``DIR/figures/<way>/`` and ``DIR/summary.json`` =
``{"total_time_s", "servoj", "registers", "program"}``; then ``DIR/report.html`` (the arm in
3-D, the plan's figures and each way's controller-side recording, :mod:`urtraj.report`), the
plan summary ``DIR/paper.summary.json`` and the Foxglove layout ``DIR/foxglove-layout.json``
beside the recordings. A :class:`urtraj.progress.Progress` shows the step, the optimizer and
each stream.

Exit 0 when every way passes its :class:`drivers.analysis.compare.Thresholds`
(:func:`demo_thresholds`): every planned setpoint commanded (servoJ: all but a few, see
below), the acceptance joint errors (<= 1e-9
rad servoj/program, <= 1e-6 rad registers), a complete recording; 1 otherwise. servoj and program
allow no extra setpoint at all. The register way allows the extras its program is documented to
produce, and only those: when a setpoint arrives a tick late, the program servos for one tick
towards the last setpoint extrapolated at constant velocity (and once after the last setpoint,
before it sees DONE). Each extra must lie within
:func:`drivers.analysis.compare.one_tick_extrapolation_rad` of the plan (the plan's own largest
one-tick extrapolation error, 4.4e-5 rad for ``paper``). Two late ticks in a row put the second
extrapolation a whole step ahead, and the next setpoint then steps back: that extra fails, as does
any invented pose. The servoJ way may lose a few setpoints and no more
(:data:`SERVOJ_MAX_LOST_FRACTION`): ur_rtde's servoJ has no buffer, so a setpoint that reaches
the controller in the same control period as the next one is overwritten before any tick
executes it (the mock records it as ``overwritten``, compare counts it as missing). That
happens on a PC without a real-time kernel even when it is nearly idle (1-3 of 974 in about one
demo in three at load average 0.5 on 2 cores); each lost setpoint is warned about with its
sample index. The register way buffers ahead and must deliver every setpoint.
Allowed extras are counted in the table and warned about, like timing (servoj
period p99 within 0.5 ms of the control period): both measure the machine's scheduling as much as
the code.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .errors import EXIT_CONTROLLER, UserError

if TYPE_CHECKING:
    from drivers.analysis.compare import Thresholds

    from .progress import Progress

WAYS = ("servoj", "registers", "program")
STEPS = ["plan", "export", "mock", *WAYS, "compare", "report"]
MAX_JOINT_ERROR_RAD = {"servoj": 1e-9, "registers": 1e-6, "program": 1e-9}
EXTRAPOLATING_WAYS: frozenset[str] = frozenset()
"""Ways whose controller-side program extrapolates over a late setpoint (extras allowed): none
since the register way's look-ahead buffer (it executes only the plan's samples)."""
SERVOJ_MAX_LOST_FRACTION = 0.005
"""Planned setpoints the servoJ way may lose (overwritten in the controller before a tick
executed them: the PC sent one late), as a fraction of the plan's samples; each is warned
about. The other ways must command every setpoint."""
MAX_PERIOD_P99_ERROR_S = 5e-4
WINDOW_MARGIN_NS = 50_000_000
"""Slack after each run's streaming window when cutting the mock's recording, ns."""
CLIENT_KEYS = ("commanded_setpoints", "period_p50_s", "period_p99_s", "period_max_s",
               "modbus_samples", "modbus_vs_rtde_max_joint_error_rad")  # fmt: skip
"""Kept from the comparison with the run's own recording (what the client sent and read)."""
RT_PRIORITY = 10
"""SCHED_FIFO priority of the streaming loops and the mock when the demo may raise it."""


def _plan(out: Path, progress: Any = None) -> tuple[Any, Path]:
    from planner.plan import plan
    from planner.scenario import load_scenario

    from .files import atomic_write_text, write_json
    from .sidecar import write_sidecar

    result = plan(load_scenario("paper"), progress=progress)
    csv = out / "paper.csv"
    atomic_write_text(csv, result.trajectory.to_csv_text())
    write_sidecar(csv, result)
    write_json(out / "paper.summary.json", result.summary())
    return result, csv


def _export(result: Any, out: Path, controller: str) -> Path:
    from urscript import render_servoj_program_from_trajectory

    from .files import atomic_write_text

    s = result.summary()
    header = {"scenario": s["scenario"], "robot": s["robot"],
              "duration": f"{s['total_time_s']:.3f} s"}  # fmt: skip
    text = render_servoj_program_from_trajectory(result.trajectory, controller=controller,
                                                 name="paper", header=header)  # fmt: skip
    path = out / "paper_servoj.script"
    atomic_write_text(path, text)
    return path


@dataclass(frozen=True)
class DemoOutcome:
    """What the demo found.

    Attributes:
        summary: ``DIR/summary.json``'s content. failures: one line per failed check (the
        demo failed when there is any). warnings: one line per warning (timing, allowed
        extras). table: the summary as printable lines. report_path: ``DIR/report.html``.
        layout_path: the Foxglove layout beside the recordings.
    """

    summary: dict[str, Any]
    failures: list[str]
    warnings: list[str]
    table: list[str]
    report_path: Path
    layout_path: Path

    @property
    def passed(self) -> bool:
        return not self.failures


def run_demo(out: Path, *, figures: bool = True, realtime: bool = True,
             progress: Progress | None = None) -> DemoOutcome:  # fmt: skip
    """Run the demo into ``out`` (see the module docstring); ``progress`` shows the steps
    (none when None).

    Raises :class:`UserError` (exit 4) when the mock cannot start or a run fails.
    """
    from .progress import Progress

    bars = progress if progress is not None else Progress(quiet=True)
    with bars.steps(STEPS, "demo") as step:
        return _run_demo(out, figures, realtime, bars, step)


def _run_demo(out: Path, figures: bool, realtime: bool, bars: Progress,
              step: Callable[[str], None]) -> DemoOutcome:  # fmt: skip
    from drivers.errors import DriverError
    from drivers.stream.preflight import JointLimits
    from drivers.stream.runner import RunOptions, run_trajectory
    from drivers.wire.errors import WireError
    from mocks.launcher import MockLaunchError, launched_mock

    from .comparison import compare_files
    from .files import write_json

    t0 = time.monotonic()
    out.mkdir(parents=True, exist_ok=True)
    step("plan")
    result, csv = _plan(out, bars.plan_callback())
    traj, robot = result.trajectory, result.scenario.robot
    controller = robot.controller_generation
    step("export")
    _export(result, out, controller)
    limits = JointLimits.for_robot(robot, result.scenario.limits)
    rt = RT_PRIORITY if realtime else 0
    modbus_port = 502 if os.geteuid() == 0 else 5020
    windows: dict[str, tuple[int, int]] = {}
    stats: dict[str, dict[str, object]] = {}
    mock_record = out / "mock.mcap"
    step("mock")
    try:
        with launched_mock(controller=controller, record=mock_record, modbus_port=modbus_port,
                           rt_priority=rt) as mock:  # fmt: skip
            bars.print(f"mock: {mock.ready_line}")
            for way in WAYS:
                step(way)
                meta = {"scenario": "paper", "trajectory": str(csv)}
                options = RunOptions(way=way, controller=controller, record=out / f"{way}.mcap",
                                     modbus_port=modbus_port, rt_priority=rt, metadata=meta,
                                     progress=bars.stream_callback(way))  # fmt: skip
                run_result = run_trajectory(mock.host, traj, robot, limits, options)
                stats[way] = dict(run_result.stats)
                # from the first streamed setpoint on: the approach is not part of the stream
                windows[way] = (run_result.stream_start_ns,
                                run_result.stream_end_ns + WINDOW_MARGIN_NS)  # fmt: skip
                bars.print(
                    f"{way}: {run_result.samples_sent} of {run_result.n_samples} samples sent"
                )
    except MockLaunchError as exc:
        raise UserError(str(exc), EXIT_CONTROLLER) from None
    except (DriverError, WireError) as exc:
        raise UserError(f"demo: {exc}", EXIT_CONTROLLER) from None
    summary: dict[str, Any] = {}
    failures = []
    warnings = []
    step("compare")
    for way in WAYS:
        report = str(out / "figures" / way) if figures else None
        cmp = compare_files(str(csv), str(mock_record), window_ns=windows[way], report=report,
                            title=f"paper via {way}")  # fmt: skip
        cmp["run_recording"] = str(out / f"{way}.mcap")
        cmp["buffer_min_samples"] = stats.get(way, {}).get("delivery.buffer_min_samples")
        own = compare_files(str(csv), str(out / f"{way}.mcap"))  # the client's own record
        cmp["client"] = {k: own.get(k) for k in CLIENT_KEYS}
        thresholds = demo_thresholds(way, traj.q_rad)
        cmp["threshold_failures"] = thresholds.failures(cmp)
        write_json(out / f"{way}.compare.json", cmp)
        summary[way] = cmp
        failures += [f"{way}: {line}" for line in cmp["threshold_failures"]]
        if way == "servoj" and cmp["missing"] and not cmp["threshold_failures"]:
            where = ", ".join(f"{a}" if a == b else f"{a}-{b}"
                              for a, b in cmp.get("missing_sample_ranges") or [])  # fmt: skip
            warnings.append(f"servoj: {cmp['missing']} of {cmp['planned_setpoints']} planned "
                            f"setpoints never executed (samples {where}): "
                            "each reached the controller in the same period as the next one "
                            "(the PC sent it late); --via registers buffers ahead")  # fmt: skip
        if cmp["extra_setpoints"] and not cmp["threshold_failures"]:
            warnings.append(f"{way}: {cmp['extra_setpoints']} extra setpoints, the program's "
                            "one-tick extrapolations over late setpoints (at most "
                            f"{cmp['max_extra_distance_rad']:.2g} rad from the plan, within "
                            f"{thresholds.max_extra_distance_rad:.2g} rad)")  # fmt: skip
    summary = {"total_time_s": time.monotonic() - t0, **summary}
    write_json(out / "summary.json", summary)
    p99 = summary["servoj"]["period_p99_s"]
    if p99 is None or abs(p99 - traj.sample_period_s) > MAX_PERIOD_P99_ERROR_S:
        warnings.insert(0, f"servoj period p99 {p99} s is more than "
                        f"{MAX_PERIOD_P99_ERROR_S * 1e3:g} ms off {traj.sample_period_s:g} s "
                        "(a loaded machine?)")  # fmt: skip
    step("report")
    page, layout = _report(out, csv, result, mock_record, windows)
    return DemoOutcome(summary, failures, warnings, table(summary), page, layout)


def _report(out: Path, csv: Path, result: Any, mock_record: Path,
            windows: dict[str, tuple[int, int]]) -> tuple[Path, Path]:  # fmt: skip
    """``report.html`` (each way as the controller received it) and the Foxglove layout."""
    from .layouts import copy_layout
    from .report import write_report
    from .report_runs import RecordingSource

    runs = [
        RecordingSource(mock_record, f"{way} (controller side)", windows[way], out / f"{way}.mcap")
        for way in WAYS
    ]
    report = write_report(out / "report.html", csv, recordings=runs, summary=result.summary())
    return report, copy_layout(out)


def demo_thresholds(way: str, planned_q: Any) -> Thresholds:
    """The demo's acceptance for one way (see the module docstring)."""
    from drivers.analysis.compare import Thresholds, one_tick_extrapolation_rad

    if way in EXTRAPOLATING_WAYS:
        return Thresholds(MAX_JOINT_ERROR_RAD[way], max_extra=None,
                          max_extra_distance_rad=one_tick_extrapolation_rad(planned_q))  # fmt: skip
    if way == "servoj":
        return Thresholds(MAX_JOINT_ERROR_RAD[way], max_missing=servoj_max_lost(len(planned_q)))
    return Thresholds(MAX_JOINT_ERROR_RAD[way])


def servoj_max_lost(n_samples: int) -> int:
    """Setpoints of an ``n_samples`` plan the servoJ way may lose (see
    :data:`SERVOJ_MAX_LOST_FRACTION`): 4 of the paper's 974."""
    return int(SERVOJ_MAX_LOST_FRACTION * n_samples)


def _fmt(value: Any, scale: float = 1.0, digits: int = 3) -> str:
    return "-" if value is None else f"{value * scale:.{digits}f}"


def table(summary: dict[str, Any]) -> list[str]:
    """The summary as a table, one string per line."""
    lines = [
        f"{'way':<10} {'planned':>7} {'cmd':>6} {'miss':>5} {'extra':>5} {'holds':>5} "
        f"{'buf min':>7} {'max err rad':>11} "
        f"{'tcp mm':>8} {'p50 ms':>7} {'p99 ms':>7} {'max ms':>7} {'track rad':>9}"
    ]
    for way in WAYS:
        c = summary[way]
        err = c["max_joint_error_rad"]
        lines.append(f"{way:<10} {c['planned_setpoints']:>7} {c['commanded_setpoints']:>6} "
              f"{c['missing']:>5} {c['extra_setpoints']:>5} {_fmt(c.get('holds'), 1, 0):>5} "
              f"{_fmt(c.get('buffer_min_samples'), 1, 0):>7} "
              f"{'-' if err is None else f'{err:.2e}':>11} "
              f"{_fmt(c['max_tcp_position_error_mm'], 1, 6):>8} "
              f"{_fmt(c['period_p50_s'], 1e3):>7} {_fmt(c['period_p99_s'], 1e3):>7} "
              f"{_fmt(c['period_max_s'], 1e3):>7} "
              f"{_fmt(c.get('tracking_max_error_rad'), 1, 4):>9}")  # fmt: skip
    lines.append(f"total {summary['total_time_s']:.1f} s")
    return lines
