"""``urtraj stream``: run a planned trajectory on a controller (servoJ, registers or program).

The work is :func:`urtraj.streaming.stream_file`. The trajectory's sidecar (``TRAJ.meta.json``,
validated by :mod:`urtraj.sidecar`) supplies the robot and the limits every sample is re-checked
against; a bare CSV is checked against the robot's own limits (the robot follows ``--controller``:
cb3 -> ur5, e-series -> ur5e). Exit codes: 0 done, 2 bad input (also an invalid sidecar, a sidecar
for another controller generation, a truncated trajectory, a ``--via program`` program larger than
a controller accepts), 3 refused by the limit check, a
period mismatch, or a robot that reports another model or calibrated table than the plan's
(read from its primary interface before anything moves; ``--force`` skips that and says so),
4 controller not ready / connection lost / protective stop / deviation, 130
interrupted (after the robot was commanded to stop).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from drivers.stream.settings import DEFAULT_LOOKAHEAD_S
from planner.controllers import CONTROLLERS

from .errors import EXIT_OK, UserError


def add_parser(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Define ``urtraj stream``."""
    p = sub.add_parser("stream", help="stream a trajectory to a UR controller (or the mock)")
    p.add_argument("trajectory", help="trajectory CSV (from urtraj plan)")
    p.add_argument("--host", required=True, help="controller address")
    p.add_argument(
        "--via",
        choices=("servoj", "registers", "program"),
        default="servoj",
        help="ur_rtde servoJ (default), RTDE registers, or an uploaded program",
    )
    p.add_argument(
        "--controller",
        choices=sorted(CONTROLLERS),
        default=None,
        help="controller generation (default: from the sidecar's robot, else cb3)",
    )
    p.add_argument("--record", help="write the run's MCAP recording here")
    p.add_argument("--lookahead-s", type=float, default=0.1, help="servoj lookahead, s")
    p.add_argument("--gain", type=float, default=300.0, help="servoj gain (100-2000)")
    p.add_argument(
        "--approach-speed-rad-s",
        type=float,
        default=1.0,
        help="joint speed of the move to the first sample, rad/s",
    )
    p.add_argument(
        "--modbus-port",
        type=int,
        default=None,
        help="also read joints and TCP pose over Modbus on this port (502 on a robot)",
    )
    p.add_argument(
        "--rt-priority",
        type=int,
        default=0,
        metavar="N",
        help="SCHED_FIFO priority 1-99 of this process during the run (needs privilege; 0: off)",
    )
    p.add_argument("--max-deviation-rad", type=float, default=0.1,
                   help="abort when actual_q is farther than this from the plan, rad")  # fmt: skip
    p.add_argument("--connect-timeout-s", type=float, default=10.0,
                   help="servoj: longest wait for ur_rtde to connect, s")  # fmt: skip
    p.add_argument("--lookahead-samples", type=int, default=None, metavar="N",
                   help="registers: setpoints kept buffered in the robot program ahead of the "
                        f"one executing, 2-1000 (default: {DEFAULT_LOOKAHEAD_S:g} s of samples, "
                        "100 on CB3, 400 on e-Series)")  # fmt: skip
    p.add_argument("--force", action="store_true",
                   help="skip the per-sample limit check and the comparison of the robot's "
                   "model and calibration with the plan's")  # fmt: skip
    p.add_argument(
        "--calibration", metavar="CAL.toml", default=None,
        help="the arm's calibration: refuse (exit 3) a trajectory planned for another table",
    )  # fmt: skip
    p.add_argument("--quiet", action="store_true", help="print nothing but errors")


def run(args: argparse.Namespace) -> int:
    """Run ``urtraj stream``; returns the exit code."""
    from drivers.stream.settings import StreamSettings

    from .progress import Progress
    from .streaming import stream_file

    try:
        settings = StreamSettings(
            lookahead_time_s=args.lookahead_s, gain=args.gain,
            approach_speed_rad_s=args.approach_speed_rad_s,
            max_deviation_rad=args.max_deviation_rad, connect_timeout_s=args.connect_timeout_s,
            lookahead_samples=args.lookahead_samples,
        )  # fmt: skip
    except ValueError as exc:
        raise UserError(str(exc)) from None
    bars = Progress(quiet=args.quiet)
    try:
        result = stream_file(
            args.trajectory, args.host, way=args.via, controller=args.controller,
            settings=settings, force=args.force,
            record=Path(args.record) if args.record else None, modbus_port=args.modbus_port,
            rt_priority=args.rt_priority, progress=bars.stream_callback(args.via),
            calibration=args.calibration,
        )  # fmt: skip
    finally:
        bars.close()
    if not args.quiet:
        s = result.summary()
        print(
            f"{args.via}: {s['samples_sent']} of {s['n_samples']} samples in "
            f"{s['stream_duration_s']:.3f} s"
            + _delivery_text(s)
            + _holds_text(s)
            + (f"; recording {s['recording']}" if s["recording"] else ""),
            file=sys.stdout,
        )
    return EXIT_OK


def _holds_text(summary: dict[str, object]) -> str:
    """``; holds: ...`` for a servoJ run (the controller's count, or inferred), else empty."""
    from drivers.stream.servo_timing import holds_text

    text = holds_text(summary)
    return f"; {text}" if text else ""


def _delivery_text(summary: dict[str, object]) -> str:
    """``; buffer minimum ...`` for a register run, else empty."""
    if "delivery.buffer_min_samples" not in summary:
        return ""
    lead = [float(summary[f"delivery.lead_{q}_s"]) * 1e3 for q in ("min", "p50", "p99", "max")]  # type: ignore[arg-type]
    return (f"; buffer minimum {summary['delivery.buffer_min_samples']} of "
            f"{summary['delivery.lookahead_samples']} samples, "
            f"{summary['delivery.late_packets']} late packets, lead min/p50/p99/max "
            f"{lead[0]:.1f}/{lead[1]:.1f}/{lead[2]:.1f}/{lead[3]:.1f} ms")  # fmt: skip
