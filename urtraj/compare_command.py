"""``urtraj compare``: planned trajectory vs the setpoints a recording says were commanded.

Reads ``/commanded/joint_positions`` (the streaming commands only: servoJ, servoj, register
setpoints; never the approach moveJ) and, when recorded, ``/robot/joint_states``; writes the
comparison JSON (:mod:`drivers.analysis.compare`) to stdout or ``--json``; ``--report DIR`` adds PNG
figures.

Exit 1, with one line per failed check on stderr, unless every planned sample was commanded,
no other setpoint was, every matched error is within ``--max-joint-error-rad`` (default
1e-6 rad) and the recording is complete and holds setpoints; each check is loosened only by
its flag (:data:`urtraj.comparison.LOOSENED_BY`). Exit 2 for a file that is no readable recording.
"""

from __future__ import annotations

import argparse
import json
import sys

from .errors import EXIT_OK, EXIT_THRESHOLD, UserError

EPILOG = """\
pairing: every planned sample is matched to one commanded setpoint (its error is measured,
however large) or counted missing; every other setpoint is extra, with its distance from the
plan. Setpoints are paired by the sample index the recording carries (urtraj stream
--record), else by arrival order (the mock's recording), placing lost and gained setpoints
by an order-preserving alignment.

sources: every recorded command is classified as a plan sample, a hold (the controller
re-executed its target: no new one came), an extrapolation or a stop ramp (the program
declares what it invents, see urscript/setpoint_source.py), or another extra; the JSON has
source_counts and source_runs, and one line says e.g. "stop ramp (37 setpoints) after sample
411". A stop ramp is neither extra nor missing (the samples after it are missing).

exit 1 (one line per failed check) unless: nothing is missing (--max-missing N), nothing is
extra (--max-extra N; allowed extras must lie within --max-extra-distance-rad of the plan,
default the joint error limit), every matched error is within --max-joint-error-rad (default
1e-6), and the recording is complete (--allow-incomplete) and holds streaming setpoints
(always required). Exit 2: not a readable recording or trajectory.
"""


def add_parser(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Define ``urtraj compare``."""
    p = sub.add_parser("compare", help="compare a trajectory with a run's recording",
                       description="Compare a planned trajectory with the setpoints a recording "
                       "says were commanded.", epilog=EPILOG,
                       formatter_class=argparse.RawDescriptionHelpFormatter)  # fmt: skip
    p.add_argument("trajectory", help="trajectory CSV (from urtraj plan)")
    p.add_argument("recording", help="MCAP recording (urtraj stream --record, or the mock's)")
    p.add_argument("--json", help="write the comparison JSON here (default: stdout)")
    p.add_argument("--report", help="folder for PNG figures")
    p.add_argument("--max-joint-error-rad", type=float, default=1e-6, metavar="RAD",
                   help="largest error of a matched setpoint, rad (default 1e-6)")  # fmt: skip
    p.add_argument(
        "--max-missing",
        type=int,
        default=0,
        metavar="N",
        help="planned samples allowed to be missing (default 0)",
    )
    p.add_argument(
        "--max-extra",
        type=int,
        default=0,
        metavar="N",
        help="setpoints allowed that are no planned sample (default 0)",
    )
    p.add_argument("--max-extra-distance-rad", type=float, default=None, metavar="RAD",
                   help="farthest an allowed extra setpoint may lie from the plan, rad "
                   "(default: --max-joint-error-rad)")  # fmt: skip
    p.add_argument(
        "--allow-incomplete",
        action="store_true",
        help="compare a recording that was cut short (no footer) as far as it goes",
    )
    p.add_argument(
        "--max-period-p99-error-s",
        type=float,
        default=None,
        metavar="S",
        help="largest |p99 command period - control period|, s (default: unchecked)",
    )


def run(args: argparse.Namespace) -> int:
    """Run ``urtraj compare``; returns 0, or 1 when a check fails."""
    from drivers.analysis.compare import Thresholds

    from .comparison import compare_recording

    try:
        thresholds = Thresholds(args.max_joint_error_rad, args.max_period_p99_error_s,
                                args.max_missing, args.max_extra, args.max_extra_distance_rad,
                                args.allow_incomplete)  # fmt: skip
    except ValueError as exc:
        flag = str(exc).split(" ", 1)[0].replace("_", "-")
        raise UserError(f"--{flag}: {str(exc).split(' ', 1)[1]}") from None
    outcome = compare_recording(args.trajectory, args.recording, thresholds,
                                json_path=args.json, report=args.report)  # fmt: skip
    if not args.json:
        sys.stdout.write(json.dumps(outcome.result, indent=2) + "\n")
    # where every commanded setpoint came from: on stdout beside a --json file, else on stderr
    print(f"urtraj compare: {args.recording}: {outcome.result['sources_text']}",
          file=sys.stdout if args.json else sys.stderr)  # fmt: skip
    for line in outcome.failure_lines():
        print(f"urtraj compare: {args.recording}: {line}", file=sys.stderr)
    return EXIT_OK if outcome.passed else EXIT_THRESHOLD
