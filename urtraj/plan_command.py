"""``urtraj plan``: plan a scenario and write the trajectory, its sidecar, summary and figures.

The work is :func:`urtraj.planning.plan_to_files`; this module parses and prints. With
``--out-dir DIR`` it plans a batch of scenarios (:mod:`urtraj.batch`): in this process, in a
pool of ``--jobs N`` processes, or on a Dask cluster (``--dask ADDRESS``)."""

from __future__ import annotations

import argparse
import math
import sys
from typing import TYPE_CHECKING

from planner.controllers import CONTROL_RATES_HZ
from planner.errors import PlannerError

from .errors import EXIT_OK, EXIT_REFUSED, UserError

if TYPE_CHECKING:
    from planner.plan import PlanOptions, PlanResult


BATCH_EPILOG = """\
batch: urtraj plan A.toml B.toml paper --out-dir DIR [--jobs N | --dask ADDRESS] plans every
scenario with the same options. NAME is the file's stem (a bundled scenario: its name);
names that collide (ignoring case) get the scenario's position appended: cell-1, cell-3.
Every plan's files are written atomically as it ends; DIR/batch.csv (scenario, T, binding
constraint, evaluations, wall time, exit code, message) is written once all have ended, and
the table is printed. A failing scenario does not stop the others. Exit code: the highest of
the scenarios' codes (0 ok < 2 bad input < 3 refused/infeasible < 4 cluster connection);
130 when interrupted (the plans already written stay, no batch.csv). --jobs 0, a missing
scenario file, --out-dir that is a file: exit 2 before any plan. A Dask scheduler that does
not answer within --dask-timeout-s: exit 4.
"""


def parse_intervals(text: str) -> tuple[float, ...]:
    """``"2.25,1.66"`` -> (2.25, 1.66); raises :class:`UserError` naming the bad entry (s).

    Their range (at least ``MIN_INTERVAL_S``, at most ``MAX_DURATION_S`` in sum) is checked by
    :class:`~planner.options.PlanOptions`.
    """
    out = []
    for i, part in enumerate(text.split(",")):
        try:
            v = float(part)
        except ValueError:
            raise UserError(
                f"--intervals entry {i + 1} {part!r} is not a number of seconds"
            ) from None
        if not (math.isfinite(v) and v > 0):
            raise UserError(
                f"--intervals entry {i + 1} is {v} s: intervals must be positive seconds"
            )
        out.append(v)
    return tuple(out)


def add_parser(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Define ``urtraj plan``."""
    p = sub.add_parser("plan", help="plan a time-optimal trajectory for a scenario",
                       epilog=BATCH_EPILOG,
                       formatter_class=argparse.RawDescriptionHelpFormatter)  # fmt: skip
    p.add_argument("scenario", nargs="+", metavar="SCENARIO",
                   help="scenario TOML file or bundled name (e.g. paper); several: a batch, "
                   "with --out-dir")  # fmt: skip
    p.add_argument("--optimizer", choices=("exact", "ga", "smooth"), default="exact")
    p.add_argument(
        "--degree",
        type=int,
        choices=(3, 5),
        help="spline degree (default: 5 for smooth, else 3)",
    )
    p.add_argument(
        "--extra-knots",
        type=int,
        choices=(0, 1, 2, 3),
        help="knots inside every key-pose interval (default: 2 for smooth, else 0)",
    )
    p.add_argument(
        "--margin",
        type=float,
        default=0.0,
        help="smooth: fraction kept free below every velocity/acceleration/jerk limit, e.g. 0.02",
    )
    p.add_argument(
        "--corridor-mm",
        type=float,
        help="smooth: largest distance (mm) from the plain cubic through the same key poses",
    )
    p.add_argument("--feasibility", choices=("exact", "hull"), default="exact")
    p.add_argument("--seed", type=int, default=0, help="GA seed (default 0)")
    p.add_argument(
        "--intervals", help="comma-separated interval durations, seconds: evaluate, do not optimize"
    )
    p.add_argument(
        "--rate-hz", type=float, choices=CONTROL_RATES_HZ, help="control rate of the samples, Hz"
    )
    p.add_argument("--out", help="trajectory CSV (its TRAJ.meta.json sidecar is written beside it)")
    p.add_argument("--summary", help="summary JSON")
    p.add_argument("--figures", help="folder for PNG figures (the paper's figures 4-12)")
    p.add_argument(
        "--allow-infeasible", action="store_true", help="write the trajectory even when infeasible"
    )
    p.add_argument(
        "--calibration", metavar="CAL.toml", default=None,
        help="plan for this calibrated arm (urtraj calibration's format; replaces the "
        "scenario's [robot] calibration)",
    )  # fmt: skip
    p.add_argument("--quiet", action="store_true",
                   help="print nothing but errors (and no progress bars)")  # fmt: skip
    b = p.add_argument_group("batch (several scenarios)")
    b.add_argument("--out-dir", metavar="DIR",
                   help="plan every SCENARIO into DIR: NAME.csv, NAME.meta.json, "
                   "NAME.summary.json each, and the table batch.csv")  # fmt: skip
    b.add_argument("--jobs", type=int, default=None, metavar="N",
                   help="plan in N processes at once (default 1: one after the other, in "
                   "this process)")  # fmt: skip
    b.add_argument("--dask", metavar="ADDRESS", default=None,
                   help="plan on the Dask cluster whose scheduler is at ADDRESS, e.g. "
                   "tcp://10.0.0.5:8786 (needs urtraj[dask] here and on the workers)")  # fmt: skip
    b.add_argument("--dask-timeout-s", type=float, default=10.0, metavar="S",
                   help="longest wait for the Dask scheduler to answer, s "
                   "(default 10)")  # fmt: skip


def run(args: argparse.Namespace) -> int:
    """Run ``urtraj plan`` with parsed arguments; returns the exit code."""
    from planner.plan import PlanOptions

    from .planning import plan_to_files
    from .progress import Progress

    intervals = parse_intervals(args.intervals) if args.intervals else None
    try:
        options = PlanOptions(
            optimizer=args.optimizer,
            feasibility=args.feasibility,
            seed=args.seed,
            intervals_s=intervals,
            rate_hz=args.rate_hz,
            degree=args.degree,
            extra_knots=args.extra_knots,
            margin=args.margin,
            corridor_mm=args.corridor_mm,
        )
    except PlannerError as exc:
        raise UserError(str(exc)) from None
    if args.out_dir is not None:
        return _run_batch(args, options)
    if len(args.scenario) > 1:
        raise UserError(f"{len(args.scenario)} scenarios given: a batch needs --out-dir DIR "
                        "for their files")  # fmt: skip
    if args.jobs is not None or args.dask is not None:
        raise UserError("--jobs and --dask plan a batch: give --out-dir DIR")
    bars = Progress(quiet=args.quiet)
    try:
        outcome = plan_to_files(
            args.scenario[0], options, out=args.out, summary=args.summary, figures=args.figures,
            allow_infeasible=args.allow_infeasible, progress=bars.plan_callback(),
            calibration=args.calibration,
        )  # fmt: skip
    finally:
        bars.close()
    if not args.quiet:
        _print(outcome.result)
        if outcome.calibration_line():
            print("  " + outcome.calibration_line())
    if not outcome.result.feasible:
        written = outcome.trajectory_written or not args.out
        print("urtraj: " + outcome.infeasible_line()
              + ("" if written else "; no trajectory written"), file=sys.stderr)  # fmt: skip
        return EXIT_REFUSED
    return EXIT_OK


def _run_batch(args: argparse.Namespace, options: PlanOptions) -> int:
    """``urtraj plan A B ... --out-dir DIR``: plan every scenario, print the table."""
    from . import batch
    from .progress import Progress

    if args.out or args.summary or args.figures:
        raise UserError("--out, --summary and --figures name one plan's files: with --out-dir "
                        "every plan's files go into DIR")  # fmt: skip
    if args.jobs is not None and args.jobs < 1:
        raise UserError(f"--jobs must be at least 1 process, got {args.jobs}")
    if args.dask is not None and args.jobs is not None:
        raise UserError("--jobs and --dask exclude each other (the cluster's workers plan in "
                        "parallel)")  # fmt: skip
    if not args.dask_timeout_s > 0:
        raise UserError(f"--dask-timeout-s must be > 0 s, got {args.dask_timeout_s} s")
    folder = batch.check_batch_inputs(args.scenario, args.out_dir)
    client = None
    if args.dask is not None:  # before any plan: exit 4 at once when it does not answer
        from .batch_dask import connect

        client = connect(args.dask, args.dask_timeout_s)
    bars = Progress(quiet=args.quiet)
    count = bars.count_callback(len(args.scenario), "plans", "plan")
    on_row = None if count is None else lambda row: count(row.name)
    try:
        batch.make_out_dir(folder)
        jobs = batch.load_jobs(args.scenario, options, allow_infeasible=args.allow_infeasible,
                               calibration=args.calibration)  # fmt: skip
        rows = batch.run_batch(jobs, folder, workers=args.jobs or 1, dask_client=client,
                               on_row=on_row)  # fmt: skip
    finally:
        bars.close()
        if client is not None:
            client.close()
    if not args.quiet:
        print("\n".join(batch.table_lines(rows)))
        print(f"table: {folder / batch.TABLE_NAME}")
    for row in rows:
        if row.code:
            print(f"urtraj: {row.name}: {row.message}", file=sys.stderr)
    return batch.exit_code(rows)


def _print(result: PlanResult) -> None:
    s = result.summary()
    b = s["binding"]
    print(
        f"{s['scenario']}: T = {s['total_time_s']:.3f} s  intervals = "
        + ", ".join(f"{v:.4f}" for v in s["intervals_s"])
        + f" s  feasible = {s['feasible']}  branch = {s['ik_branch']['label']}"
    )
    print(
        "  ratios: "
        + ", ".join(f"{k} {v:.4f}" for k, v in s["ratios"].items())
        + f"\n  binding: {b['constraint']} axis {b['axis'] + 1} at t = {b['time_s']:.3f} s"
        + f" ({b['segment']})\n  {s['optimizer']} / {s['feasibility']}: {s['evaluations']} "
        + f"evaluations, {s['wall_time_s']:.3f} s, {s['samples']} samples at {s['rate_hz']:.0f} Hz"
        + f"\n  spline: degree {s['degree']} ({s['continuity']}), {s['extra_knots']} extra knots"
        + " per interval; max joint jerk "
        + ", ".join(f"{v:.3g}" for v in s["max_jerk"]["joint_rad_s3"])
        + " rad/s^3"
        + (
            ""
            if s["corridor_distance_mm"] is None
            else f"; {s['corridor_distance_mm']:.2f} mm from the plain cubic"
            + ("" if s["corridor_mm"] is None else f" (corridor {s['corridor_mm']:g} mm)")
        )
    )
    if "collision" in s:
        print("  " + collision_line(s))


def collision_line(s: dict) -> str:  # type: ignore[type-arg]
    """``collision: min 16.0 mm (wrist_2 / camera housing) at t = 0.752 s (P1-P2), certified
    between samples; avoided: T 6.392 s vs 7.784 s (-1.392 s) for the colliding plan``."""
    c = s["collision"]
    line = (
        f"collision: min {c['min_distance_mm']:.1f} mm ({c['pair']}) at t = {c['time_s']:.3f} s "
        f"({c['segment']}), {c['pairs']} pairs x {c['samples']} samples, "
        + ("certified between samples" if c["certified"] else
           f"NOT certified ({c['certified_pair']} {-c['certified_margin_mm']:.1f} mm inside "
           "its clearance)")
    )  # fmt: skip
    if c["colliding_plan_time_s"] is not None:
        cost = c["avoidance_cost_s"]
        line += (
            f"; avoided: T = {s['total_time_s']:.3f} s against {c['colliding_plan_time_s']:.3f} s "
            f"for the colliding plan through the same key poses ({cost:+.3f} s, "
            f"{100.0 * cost / c['colliding_plan_time_s']:+.1f} %)"
        )
    if c.get("obstacle_free_time_s") is not None:
        free = c["obstacle_free_time_s"]
        line += (
            f"; the same spline and optimizer without the obstacles: {free:.3f} s (obstacles "
            f"cost {s['total_time_s'] - free:+.3f} s)"
        )
    return line
