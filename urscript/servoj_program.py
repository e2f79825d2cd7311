"""Export a sampled joint trajectory as a self-contained URScript ``servoj`` program.

The program (``def urtraj_<name>():`` ... ``end``) starts with a comment header, moves to the
first sample with a slow ``movej``, then issues exactly one ``servoj(q, t=<control period>,
lookahead_time=..., gain=...)`` per sample, the first sample included, so the stream the
controller receives equals the planned samples; it ends with ``stopj``.

Two forms, identical in what they command:

- ``"literal"``: one ``servoj`` line per sample (easy to read, long: ~150 characters a sample).
- ``"compact"``: the samples as flat float lists (6 values per sample), all of one length and
  each on a line of at most :data:`MAX_LINE_CHARS` characters, walked in turn by a small
  helper function with a ``while`` loop. Flat lists (not lists of lists) work on CB3 as on
  e-Series controllers.

Floats are written with :func:`urscript.parameters.format_float` (shortest exact positional form),
so every joint value reads back bit-identical. The program obeys
:func:`urscript.file_rules.check_program_file_rules`. Limit checks are the caller's job.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

from planner.trajectory import Trajectory

from .controllers import check_sample_period, get_controller
from .errors import ExportParameterError
from .parameters import ApproachSettings, ServoSettings, format_float, format_float_list
from .render import render_template
from .tool_setup import ToolSetup

#: Longest line the compact form writes (characters, indentation included), unless a single
#: sample is longer than this (then it gets a line of its own).
MAX_LINE_CHARS = 2000

Form = Literal["compact", "literal"]
FORMS: tuple[str, ...] = ("compact", "literal")


def program_function_name(name: str) -> str:
    """``urtraj_<name>`` with every run of characters outside ``[A-Za-z0-9_]`` turned into
    ``_`` (``"pick & place"`` -> ``"urtraj_pick_place"``; empty -> ``"urtraj_program"``)."""
    body = re.sub(r"[^A-Za-z0-9_]+", "_", name).strip("_") or "program"
    return f"urtraj_{body}"[:63]


def comment_text(text: str) -> str:
    """``text`` made safe for one URScript comment line: ASCII (non-ASCII as ``\\u`` escapes),
    control characters and line breaks as spaces."""
    ascii_text = str(text).encode("ascii", "backslashreplace").decode("ascii")
    return re.sub(r"[\x00-\x1f\x7f]+", " ", ascii_text).strip()


def header_block(lines: list[tuple[str, str]]) -> str:
    """Indented comment lines ``  # key: value``."""
    return "\n".join(
        f"  # {comment_text(k)}: {comment_text(v)}" if k else f"  # {comment_text(v)}"
        for k, v in lines
    )


def _check_samples(q_rad: ArrayLike) -> np.ndarray:
    q = np.asarray(q_rad, dtype=float)
    if q.ndim != 2 or q.shape[1] != 6 or q.shape[0] < 1:
        raise ExportParameterError(
            f"q_rad must have shape (N, 6) with N >= 1, got {q.shape}", parameter="q_rad"
        )
    bad = np.argwhere(~np.isfinite(q))
    if bad.size:
        i, j = (int(v) for v in bad[0])
        raise ExportParameterError(
            f"q_rad[{i}, {j}] is {float(q[i, j])!r} rad; every joint value must be finite",
            parameter="q_rad",
            value=float(q[i, j]),
            unit="rad",
        )
    return q


def samples_per_chunk(sample_texts: list[str]) -> int:
    """How many samples one compact-form chunk holds so the longest possible chunk line fits
    :data:`MAX_LINE_CHARS` (at least 1, at most the number of samples)."""
    longest = max(len(t) for t in sample_texts)
    budget = MAX_LINE_CHARS - len(_CHUNK_PREFIX) - len(_CHUNK_SUFFIX_MAX)
    return max(1, min(len(sample_texts), (budget + 2) // (longest + 2)))


_CHUNK_PREFIX, _CHUNK_SUFFIX_MAX = "  urtraj_servo_chunk([", "], 999999)"


def _compact_block(q: np.ndarray, servo: dict[str, str]) -> str:
    # Every chunk list has the same length (the last one is padded by repeating its final
    # sample, never executed: n_samples bounds the loop). URScript lists have a fixed length
    # once created, so one parameter should always receive lists of one length.
    texts = [", ".join(format_float(v) for v in row) for row in q.tolist()]
    size = samples_per_chunk(texts)
    calls = []
    for start in range(0, len(texts), size):
        group = texts[start : start + size]
        padded = group + [group[-1]] * (size - len(group))
        calls.append(f"{_CHUNK_PREFIX}{', '.join(padded)}], {len(group)})")
    return render_template(
        "servoj_compact_block.script", {**servo, "chunk_calls": "\n".join(calls)}
    ).rstrip("\n")


def _literal_block(q: np.ndarray, servo: dict[str, str]) -> str:
    tail = (
        f", t={servo['control_period_s']}, lookahead_time={servo['lookahead_time_s']}, "
        f"gain={servo['gain']})"
    )
    lines = [f"  servoj({format_float_list(row)}{tail}" for row in q.tolist()]
    return render_template("servoj_literal_block.script", {"servo_lines": "\n".join(lines)}).rstrip(
        "\n"
    )


def render_servoj_program(
    q_rad: ArrayLike,
    *,
    sample_period_s: float,
    controller: str,
    name: str,
    header: Mapping[str, str],
    form: Form = "compact",
    lookahead_time_s: float = 0.1,
    gain: float = 300,
    movej_speed_rad_s: float = 0.5,
    movej_accel_rad_s2: float = 0.5,
    stopj_decel_rad_s2: float = 2.0,
    tool: ToolSetup | None = None,
) -> str:
    """The URScript program that streams the joint samples ``q_rad`` with ``servoj``.

    Args:
        q_rad: joint positions, rad, shape (N, 6), one row per control period.
        sample_period_s: spacing of the rows, s; must equal the controller's control period
            within 1e-9 s.
        controller: ``"cb3"`` (0.008 s) or ``"e-series"`` (0.002 s).
        name: program name; sanitized into the identifier ``urtraj_<name>``.
        header: ``key -> value`` lines for the comment header, in order (scenario, duration,
            limits, generator version, ...); made ASCII and single-line.
        form: ``"compact"`` (chunked lists walked by a loop) or ``"literal"`` (one line a sample).
        lookahead_time_s: servoj lookahead_time, s, 0.03-0.2.
        gain: servoj gain, 100-2000.
        movej_speed_rad_s: speed of the approach movej to the first sample, rad/s, 0.01-1.05.
        movej_accel_rad_s2: its acceleration, rad/s^2, 0.01-1.4.
        stopj_decel_rad_s2: final stopj deceleration, rad/s^2, 0.1-10.
        tool: the TCP and payload the plan refers to (:class:`urscript.tool_setup.ToolSetup`),
            set before the program moves; None: not set.

    Returns:
        The program text: ASCII, ``\\n`` line ends, ``def ...():`` first, ``end`` last.

    Raises:
        ExportParameterError: a parameter is out of range, the controller is unknown, the sample
            period does not match it, or ``q_rad`` is malformed; the message names value and unit.
    """
    ctrl = get_controller(controller)
    check_sample_period(ctrl, float(sample_period_s))
    settings = ServoSettings(lookahead_time_s=lookahead_time_s, gain=gain)
    approach = ApproachSettings(movej_speed_rad_s, movej_accel_rad_s2, stopj_decel_rad_s2)
    if form not in FORMS:
        raise ExportParameterError(
            f"form {form!r} is not one of {', '.join(FORMS)}", parameter="form", value=form
        )
    q = _check_samples(q_rad)
    function_name = program_function_name(name)
    period = ctrl.control_period_s
    servo = {
        "control_period_s": format_float(period),
        "lookahead_time_s": format_float(settings.lookahead_time_s),
        "gain": format_float(settings.gain),
    }
    n = q.shape[0]
    lines: list[tuple[str, str]] = [("", f"urtraj servoj program, {form} form; do not edit")]
    lines += [(str(k), str(v)) for k, v in header.items()]
    lines += [
        ("controller", ctrl.summary),
        ("samples", f"{n}, one servoj each, {(n - 1) * period:.6g} s of motion"),
        ("servoj", f"t={servo['control_period_s']} s, lookahead_time="
                   f"{servo['lookahead_time_s']} s, gain={servo['gain']}"),
        ("approach", f"movej to sample 0 at {approach.movej_speed_rad_s:g} rad/s, "
                     f"{approach.movej_accel_rad_s2:g} rad/s^2"),
    ]  # fmt: skip
    block = _compact_block(q, servo) if form == "compact" else _literal_block(q, servo)
    setup = [] if tool is None else tool.lines()
    return render_template(
        "servoj_program.script",
        {
            "function_name": function_name,
            "header": header_block(lines),
            "cell_setup": "".join(f"  {line}\n" for line in setup),
            "first_q_rad": format_float_list(q[0].tolist()),
            "movej_accel_rad_s2": format_float(approach.movej_accel_rad_s2),
            "movej_speed_rad_s": format_float(approach.movej_speed_rad_s),
            "servo_block": block,
            "stopj_decel_rad_s2": format_float(approach.stopj_decel_rad_s2),
        },
    )


def render_servoj_program_from_trajectory(
    trajectory: Trajectory,
    *,
    controller: str,
    name: str,
    header: Mapping[str, str],
    form: Form = "compact",
    lookahead_time_s: float = 0.1,
    gain: float = 300,
    movej_speed_rad_s: float = 0.5,
    movej_accel_rad_s2: float = 0.5,
    stopj_decel_rad_s2: float = 2.0,
    tool: ToolSetup | None = None,
) -> str:
    """:func:`render_servoj_program` for ``trajectory.q_rad`` at its ``sample_period_s``."""
    return render_servoj_program(
        trajectory.q_rad,
        sample_period_s=trajectory.sample_period_s,
        controller=controller,
        name=name,
        header=header,
        form=form,
        lookahead_time_s=lookahead_time_s,
        gain=gain,
        movej_speed_rad_s=movej_speed_rad_s,
        movej_accel_rad_s2=movej_accel_rad_s2,
        stopj_decel_rad_s2=stopj_decel_rad_s2,
        tool=tool,
    )
