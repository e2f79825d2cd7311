"""How a setpoint program says where each ``servoj`` target it commands comes from.

A register program commands more than the plan's samples: the lockstep program
(:mod:`urscript.rtde_program`) extrapolates over a late setpoint, the look-ahead program
(:mod:`urscript.lookahead_program`) ramps the arm down after an underflow. Each writes the
source of the target it is about to command into one output integer register (a
:class:`SetpointSource` value) before the ``servoj``, and names that register in a header
comment line (:func:`directive_line`)::

    # setpoint source register: output_int_register_29 (1 plan sample, 2 extrapolation, 3 stop ramp)

A real controller ignores the comment and publishes the register like any other RTDE output,
so a client can log it per control period; the mock reads the comment
(:func:`declared_source_register`) and records the register's value with every ``servoj`` of
the program, so a comparison classifies every commanded setpoint by its source. A program
without the line commands plan samples only as far as the recording can tell.
"""

from __future__ import annotations

import re
from enum import IntEnum


class SetpointSource(IntEnum):
    """Values of a program's setpoint-source register (0: nothing declared yet)."""

    PLAN = 1
    """A sample of the plan, as the client sent it."""
    EXTRAPOLATION = 2
    """Invented by the program: the last setpoint extrapolated over a late one."""
    STOP_RAMP = 3
    """Invented by the program: a deceleration to rest after the client fell behind."""

    @property
    def recorded_name(self) -> str:
        """The name a recording gives this source (``plan``, ``extrapolation``, ``stop_ramp``)."""
        return self.name.lower()


DIRECTIVE_KEY = "setpoint source register"
_DIRECTIVE = re.compile(
    r"^[ \t]*#[ \t]*" + re.escape(DIRECTIVE_KEY) + r":[ \t]*output_int_register_(\d+)\b",
    re.MULTILINE,
)


def directive_value(register: int) -> str:
    """The value part of the header line naming ``register`` (after ``"<key>: "``)."""
    codes = ", ".join(f"{int(s)} {s.name.lower().replace('_', ' ')}" for s in SetpointSource)
    return f"output_int_register_{register} ({codes})"


def directive_line(register: int) -> str:
    """The header comment line declaring ``register`` as the setpoint-source register."""
    return f"  # {DIRECTIVE_KEY}: {directive_value(register)}"


def declared_source_register(program_text: str) -> int | None:
    """The output integer register a program declares as its setpoint-source register (the
    first declaration), or None."""
    m = _DIRECTIVE.search(program_text)
    return int(m.group(1)) if m else None
