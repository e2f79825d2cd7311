"""URScript programs as files: the library behind ``urtraj export``.

Programs are rendered completely in memory and then written atomically
(:func:`urtraj.files.atomic_write_text`), so a refused export leaves no file behind.
"""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING

from . import __version__
from .errors import UserError
from .files import atomic_write_text

if TYPE_CHECKING:
    from urscript.servoj_program import Form
    from urscript.tool_setup import ToolSetup

    from .sidecar import Sidecar


@contextlib.contextmanager
def _script_errors_are_bad_input() -> Iterator[None]:
    """A :class:`urscript.errors.ScriptError` inside the block becomes a :class:`UserError`."""
    from urscript.errors import ScriptError

    try:
        yield
    except ScriptError as exc:
        raise UserError(str(exc)) from None


def servoj_program_text(trajectory: str, *, controller: str, form: Form = "compact",
                        lookahead_time_s: float = 0.1, gain: float = 300.0,
                        name: str | None = None, force: bool = False,
                        calibration: str | Path | None = None,
                        host: str | None = None) -> str:  # fmt: skip
    """The servoj program replaying ``trajectory`` (a CSV path with its sidecar).

    Every sample is re-checked first unless ``force``; with ``calibration`` (the arm's
    calibration file) a trajectory planned for another table is refused (exit 3) unless
    ``force``. With ``host`` (the robot the program is for) a trajectory for another model or
    calibrated table than that robot reports is refused too (exit 3; exit 4 when it cannot be
    read), unless ``force``. Raises :class:`UserError` (exit 2 bad input, exit 3 refused by a
    re-check).
    """
    from urscript.controllers import get_controller
    from urscript.servoj_program import render_servoj_program_from_trajectory

    from .trajectory_files import (
        FORCE_WARNING,
        check_calibration_matches,
        check_robot_matches,
        load_trajectory,
        recheck,
    )

    with _script_errors_are_bad_input():
        period = get_controller(controller).control_period_s
    loaded = load_trajectory(trajectory, controller)
    if not force:
        recheck(loaded, period, controller)
        if calibration is not None:
            check_calibration_matches(loaded, calibration)
        if host is not None:
            check_robot_matches(loaded, host)
    elif host is not None:
        print(f"urtraj: warning: {FORCE_WARNING}", file=sys.stderr)
    meta = loaded.metadata
    header = {
        "scenario": str(meta.get("scenario", loaded.path.stem)),
        "total_time_s": f"{loaded.trajectory.duration_s:.6f}",
        "robot": loaded.robot.name,
        **(_cell_header(loaded.sidecar)),
        "limits": loaded.limits_source
        + (" (re-check skipped: --force)" if force else ", every sample re-checked"),
        "generator": f"urtraj {__version__}",
    }
    with _script_errors_are_bad_input():
        return render_servoj_program_from_trajectory(
            loaded.trajectory, controller=controller, name=name or header["scenario"],
            header=header, form=form, lookahead_time_s=lookahead_time_s, gain=gain,
            tool=_tool(loaded.sidecar),
        )  # fmt: skip


def _cell_header(sidecar: Sidecar | None) -> dict[str, str]:
    """Header lines naming the cell the plan is for (TCP, payload, calibration)."""
    if sidecar is None:
        return {}
    out = {}
    if any(sidecar.tcp_m_rad):
        out["tcp"] = f"{[round(v, 9) for v in sidecar.tcp_m_rad]} (m, rad, flange frame)"
    if sidecar.payload_kg:
        out["payload"] = f"{sidecar.payload_kg:g} kg at {list(sidecar.payload_cog_m)} m"
    if sidecar.calibration_checksum is not None:
        out["calibration"] = f"checksum {sidecar.calibration_checksum}"
    return out


def _tool(sidecar: Sidecar | None) -> ToolSetup | None:
    """The TCP and payload the program sets before it moves: those the sidecar records when
    the plan refers to a tool or a payload (a bare flange without payload sets nothing, so
    programs of such plans are unchanged)."""
    from urscript.tool_setup import ToolSetup

    if sidecar is None or (not any(sidecar.tcp_m_rad) and sidecar.payload_kg == 0.0):
        return None
    return ToolSetup(sidecar.tcp_m_rad, sidecar.payload_kg, sidecar.payload_cog_m)


def rtde_program_text(*, controller: str, register_base: int = 24,
                      lookahead_time_s: float = 0.1, gain: float = 300.0,
                      lookahead_samples: int | None = None) -> str:  # fmt: skip
    """The look-ahead RTDE setpoint program ``urtraj stream --via registers`` uploads
    (:func:`urscript.lookahead_program.render_lookahead_program`; protocol in that module and in
    the template), for a client of one's own: a ring buffer of ``lookahead_samples`` setpoints
    (None: :data:`drivers.stream.settings.DEFAULT_LOOKAHEAD_S` worth, as the streamer uses).
    Raises :class:`UserError` (exit 2)."""
    from drivers.stream.settings import StreamSettings
    from urscript.controllers import get_controller
    from urscript.lookahead_program import render_lookahead_program

    with _script_errors_are_bad_input():
        period = get_controller(controller).control_period_s
        try:
            capacity = StreamSettings(lookahead_samples=lookahead_samples).lookahead_for(period)
        except ValueError as exc:
            raise UserError(f"--lookahead-samples: {exc}") from None
        return render_lookahead_program(controller=controller, capacity=capacity,
                                        register_base=register_base,
                                        lookahead_time_s=lookahead_time_s, gain=gain)  # fmt: skip


def write_program(path: str | Path, text: str, *, allow_large: bool = False) -> Path:
    """Write a rendered program atomically; returns the path.

    A program larger than a controller accepts (:data:`urscript.file_rules.MAX_PROGRAM_BYTES`)
    is refused (:class:`UserError`, exit 2, nothing written) unless ``allow_large`` (then a
    warning goes to stderr).
    """
    from urscript.errors import ProgramTooLargeError
    from urscript.file_rules import check_program_size

    try:
        check_program_size(len(text.encode("utf-8")))
    except ProgramTooLargeError as exc:
        if not allow_large:
            raise UserError(
                f"{exc}; or pass --allow-large-program to write it for a controller known to "
                "accept larger programs"
            ) from None
        print(f"urtraj: warning: {exc}; written anyway (--allow-large-program)", file=sys.stderr)
    atomic_write_text(path, text)
    return Path(path)
