"""The one servo-settings type of a run, shared by the servoJ, register and program ways.

Every field is checked once, here; a way reads the fields that concern it (the servoJ way the
watchdog and stale-state fields, the register way ``register_base`` and ``ready_timeout_s``).
The ``servoj`` ranges are urscript's (:data:`urscript.parameters.LOOKAHEAD_TIME_RANGE_S`,
:data:`urscript.parameters.GAIN_RANGE`), which UR documents and ur_rtde enforces.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from planner.controllers import CONTROL_RATES_HZ, MAX_RTDE_REGISTERS
from urscript.parameters import GAIN_RANGE, LOOKAHEAD_TIME_RANGE_S

SEND_PHASE = 0.5
"""When to send each setpoint, as a fraction of a control period after the controller tick the
latest output package belongs to: mid-period. The program reads the registers once per cycle,
shortly after a tick, which is also when the tick's output package goes out; answering at once
races with that read (a setpoint read a cycle early is overwritten by the next one, one read a
cycle late makes the program extrapolate). Mid-period packets land far from both reads; the
cost is half a period of latency, irrelevant for a pre-planned trajectory.

The tick's time on this PC's clock is the package's RTDE ``timestamp`` (controller time) plus
the smallest (arrival - timestamp) seen so far, so a package this PC read late still gets its
setpoint sent in its own period."""

#: Registers the look-ahead program uses from ``register_base`` on (doubles b .. b+6P-1 for P
#: setpoints per package, ints b .. b+4): at least one setpoint must fit.
REGISTERS_PER_STREAM = 6

DEFAULT_LOOKAHEAD_S = 0.8
"""Register way: the program's default buffer, as a time, s (100 samples on CB3, 400 on
e-Series). Measured on a 2-core machine with two busy loops beside client and mock (paper plan):
with other work beside them as well (load average 2-4) the client's lead dipped by up to 40 ms
at 125 Hz and up to 190 ms at 500 Hz, and a 128 ms buffer underflowed at 500 Hz; at load
average 7-9 a 0.5 s buffer underflowed at 500 Hz in 2 of 5 runs (the client fell 250 samples
behind) and dipped to 62 of 250 in a third."""
LOOKAHEAD_SAMPLES_RANGE = (2, 1000)


@dataclass(frozen=True)
class StreamSettings:
    """How a run tracks its trajectory.

    Attributes:
        lookahead_time_s: servoj ``lookahead_time``, s, 0.03-0.2.
        gain: servoj ``gain``, dimensionless, 100-2000.
        approach_speed_rad_s, approach_accel_rad_s2: the move to the first sample, rad/s and
            rad/s^2 (a program's own ``movej`` is capped at UR's defaults, 1.05 and 1.4).
        start_tolerance_rad: largest joint error to the first sample after the approach, rad.
        max_deviation_rad: abort when actual_q is farther than this from every sample
            commanded in the last ``lookahead + deviation_window_s``, rad.
        deviation_window_s: extra lag allowed on top of the lookahead, s.
        watchdog_hz: servoJ way: ur_rtde watchdog rate, Hz (0 disables).
        servo_stop_decel_rad_s2: servoJ way: servoStop deceleration, rad/s^2.
        stale_state_s: servoJ way: abort as "dropped" when the RTDE timestamp stops
            advancing this long, s.
        send_phase: servoJ and register ways: when in a control period to send, as a fraction
            of the period after the controller tick, 0-0.9.
        register_base: register way: first RTDE register b (b .. b+7 are used).
        ready_timeout_s: register way: longest wait for the program's READY after the upload, s.
        lookahead_samples: register way: setpoints the client keeps buffered in the program
            ahead of the one executing, 2-1000; None: :data:`DEFAULT_LOOKAHEAD_S` worth.
        connect_timeout_s: servoJ way: longest time each ur_rtde interface may take to connect
            (its constructor), s; past it the worker process is abandoned.
        stall_timeout_s: servoJ way: longest silence of the streaming worker, s; past it the
            worker is abandoned and the robot stopped through fresh sockets.
    """

    lookahead_time_s: float = 0.1
    gain: float = 300.0
    approach_speed_rad_s: float = 1.0
    approach_accel_rad_s2: float = 1.4
    start_tolerance_rad: float = 1e-3
    max_deviation_rad: float = 0.1
    deviation_window_s: float = 0.05
    watchdog_hz: float = 10.0
    servo_stop_decel_rad_s2: float = 10.0
    stale_state_s: float = 0.25
    send_phase: float = SEND_PHASE
    register_base: int = 24
    ready_timeout_s: float = 3.0
    connect_timeout_s: float = 10.0
    stall_timeout_s: float = 2.0
    lookahead_samples: int | None = None

    def __post_init__(self) -> None:
        checks = (
            ("lookahead_time_s", self.lookahead_time_s, *LOOKAHEAD_TIME_RANGE_S, "s"),
            ("gain", self.gain, *GAIN_RANGE, ""),
            ("approach_speed_rad_s", self.approach_speed_rad_s, 0.01, 3.14, "rad/s"),
            ("approach_accel_rad_s2", self.approach_accel_rad_s2, 0.01, 40.0, "rad/s^2"),
            ("start_tolerance_rad", self.start_tolerance_rad, 1e-9, 0.1, "rad"),
            ("max_deviation_rad", self.max_deviation_rad, 1e-4, 3.2, "rad"),
            ("deviation_window_s", self.deviation_window_s, 0.0, 1.0, "s"),
            ("watchdog_hz", self.watchdog_hz, 0.0, max(CONTROL_RATES_HZ), "Hz"),
            ("servo_stop_decel_rad_s2", self.servo_stop_decel_rad_s2, 0.1, 40.0, "rad/s^2"),
            ("stale_state_s", self.stale_state_s, 0.01, 10.0, "s"),
            ("send_phase", self.send_phase, 0.0, 0.9, "of a period"),
            ("ready_timeout_s", self.ready_timeout_s, 0.01, 600.0, "s"),
            ("connect_timeout_s", self.connect_timeout_s, 0.1, 600.0, "s"),
            ("stall_timeout_s", self.stall_timeout_s, 0.05, 60.0, "s"),
        )
        for name, value, low, high, unit in checks:
            if not (math.isfinite(value) and low <= value <= high):
                raise ValueError(f"{name} = {value!r} is outside {low:g}-{high:g} {unit}".rstrip())
        low, high = LOOKAHEAD_SAMPLES_RANGE
        if self.lookahead_samples is not None and not low <= self.lookahead_samples <= high:
            raise ValueError(f"lookahead_samples = {self.lookahead_samples} is outside "
                             f"{low}-{high} samples")  # fmt: skip
        top = MAX_RTDE_REGISTERS - REGISTERS_PER_STREAM
        if not 0 <= self.register_base <= top:
            raise ValueError(f"register_base must be in 0-{top}, got {self.register_base}")

    def lookahead_for(self, control_period_s: float) -> int:
        """The register way's buffer size for a control period (s), samples."""
        if self.lookahead_samples is not None:
            return self.lookahead_samples
        low, high = LOOKAHEAD_SAMPLES_RANGE
        return min(high, max(low, math.ceil(DEFAULT_LOOKAHEAD_S / control_period_s - 1e-9)))
