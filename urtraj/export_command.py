"""``urtraj export``: URScript programs from a planned trajectory (``urscript``) and the RTDE
look-ahead setpoint program ``urtraj stream --via registers`` uploads (``rtde-program``).
Every sample is re-checked first unless ``--force``.

The work is :mod:`urtraj.exporting`. A program larger than a controller accepts
(:data:`urscript.file_rules.MAX_PROGRAM_BYTES`) is refused (exit 2, nothing written), naming both
sizes and suggesting to stream the trajectory; ``--allow-large-program`` writes it anyway, with a
warning, for a controller known to accept larger programs."""

from __future__ import annotations

import argparse

from planner.controllers import CONTROLLERS

from .errors import EXIT_OK


def add_parser(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Define ``urtraj export urscript`` and ``urtraj export rtde-program``."""
    p = sub.add_parser("export", help="write URScript programs")
    kinds = p.add_subparsers(dest="kind", required=True, metavar="KIND")
    u = kinds.add_parser("urscript", help="a servoj program that replays a trajectory CSV")
    u.add_argument("trajectory", help="trajectory CSV written by urtraj plan")
    u.add_argument("--controller", choices=sorted(CONTROLLERS), required=True)
    u.add_argument("--out", required=True, help="program file to write (PROG.script)")
    u.add_argument("--form", choices=("compact", "literal"), default="compact")
    u.add_argument(
        "--lookahead-s", type=float, default=0.1, help="servoj lookahead_time, s (0.03-0.2)"
    )
    u.add_argument("--gain", type=float, default=300.0, help="servoj gain (100-2000)")
    u.add_argument("--name", help="program name (default: the scenario name)")
    u.add_argument("--force", action="store_true", help="skip the limit re-check (not recommended)")
    u.add_argument(
        "--calibration", metavar="CAL.toml", default=None,
        help="the arm's calibration: refuse (exit 3) a trajectory planned for another table",
    )  # fmt: skip
    u.add_argument(
        "--host", default=None,
        help="the robot the program is for: refuse (exit 3) a trajectory for another model or "
        "calibration than it reports (read from its primary interface, 30001)",
    )  # fmt: skip
    from urscript.file_rules import MAX_PROGRAM_BYTES

    u.add_argument(
        "--allow-large-program",
        action="store_true",
        help=f"write a program larger than a controller accepts ({MAX_PROGRAM_BYTES:,} bytes) "
        "anyway, with a warning, for a controller known to accept larger programs",
    )
    r = kinds.add_parser(
        "rtde-program",
        help="the look-ahead program urtraj stream --via registers runs: a ring buffer fed with "
        "setpoints over RTDE registers, one executed per control period",
        description="Write the look-ahead RTDE setpoint program that urtraj stream --via "
        "registers uploads, for a client of your own. Protocol (registers, handshake, underflow "
        "stop ramp): the program's header, urscript/lookahead_program.py and the README.",
    )
    r.add_argument("--controller", choices=sorted(CONTROLLERS), required=True)
    r.add_argument("--out", required=True, help="program file to write (PROG.script)")
    r.add_argument(
        "--register-base", type=int, default=24,
        help="first register b used (default 24, UR's range for RTDE clients; 0-42): doubles "
        "b..b+23, input ints b..b+3, output ints b..b+5",
    )  # fmt: skip
    from drivers.stream.settings import DEFAULT_LOOKAHEAD_S

    r.add_argument(
        "--lookahead-samples", type=int, default=None, metavar="N",
        help="ring buffer size, setpoints, 2-1000 (default: "
        f"{DEFAULT_LOOKAHEAD_S:g} s of samples, 100 on CB3, 400 on e-Series, as the streamer)",
    )  # fmt: skip
    r.add_argument(
        "--lookahead-s", type=float, default=0.1, help="servoj lookahead_time, s (0.03-0.2)"
    )
    r.add_argument("--gain", type=float, default=300.0, help="servoj gain (100-2000)")


def run(args: argparse.Namespace) -> int:
    """Run ``urtraj export``: render completely, then write atomically (no partial file)."""
    from .exporting import rtde_program_text, servoj_program_text, write_program

    if args.kind == "urscript":
        text = servoj_program_text(
            args.trajectory, controller=args.controller, form=args.form,
            lookahead_time_s=args.lookahead_s, gain=args.gain, name=args.name, force=args.force,
            calibration=args.calibration, host=args.host,
        )  # fmt: skip
    else:
        text = rtde_program_text(controller=args.controller, register_base=args.register_base,
                                 lookahead_time_s=args.lookahead_s, gain=args.gain,
                                 lookahead_samples=args.lookahead_samples)  # fmt: skip
    write_program(args.out, text, allow_large=getattr(args, "allow_large_program", False))
    return EXIT_OK
