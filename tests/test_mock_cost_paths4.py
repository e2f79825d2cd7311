"""The fourth cost pass's shortcuts give what the general code gives.

- :meth:`mocks.rtde_connection.RtdeServerConnection.input_values` (one whole input package
  decoded without frames or events) returns the values of :meth:`receive_data`'s
  :class:`InputReceived` for the same bytes, and declines (None, nothing consumed) everything
  else: split, merged, truncated or unknown packages, other message types, protocol 1, a pending
  partial frame. Seeded random recipes and streams.
- The servo checker's cached float lists are always the floats of its remembered arrays.
- The control-script emulation's per-command layout table records the same extra fields as
  the loop over the parameter names it replaced, with parameters missing from the recipe too.
- ``Controller.servo`` adopts the checker's own array of the setpoint (one conversion).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from drivers.wire.rtde_fields import INPUT_FIELDS, Recipe
from drivers.wire.rtde_protocol import (
    ControllerVersion,
    DataPackage,
    RequestProtocolVersion,
    SetupInputs,
)
from mocks.controller import HOME_Q_RAD, Controller, ServoTarget
from mocks.recording import MockJournal, NullRecorder
from mocks.rtde_connection import InputOwnership, InputReceived, RtdeServerConnection
from mocks.safety import ServoSetpointChecker
from mocks.urcontrol import (
    COMMAND_NAMES,
    PARAMETER_NAMES,
    SETPOINT_COMMANDS,
    SETPOINT_KIND,
    UrRtdeControlScript,
)
from planner.controllers import CONTROLLERS
from tests.test_mock_controller import SCRIPT, Sink
from tests.test_rtde_recipe_codec import _value

RNG_SEED = 20261216


def _connection(protocol: int, recipes: list[tuple[str, ...]]) -> RtdeServerConnection:
    spec = CONTROLLERS["e-series"]
    conn = RtdeServerConnection(1, ControllerVersion(*spec.version), 500.0, InputOwnership())
    conn.receive_data(RequestProtocolVersion(protocol).pack(), 0)
    for names in recipes:
        conn.receive_data(SetupInputs(names).pack(), 0)
    return conn


@pytest.mark.parametrize("protocol", [2, 1])
def test_input_values_equal_receive_data_and_decline_the_rest(protocol: int) -> None:
    rng = np.random.default_rng(RNG_SEED + protocol)
    names = sorted(INPUT_FIELDS)
    recipes = [tuple(rng.choice(names, size=int(rng.integers(1, 14)), replace=False))
               for _ in range(3)]  # fmt: skip
    fast, general = _connection(protocol, recipes), _connection(protocol, recipes)
    taken = declined = 0
    for _ in range(400):
        rid = int(rng.integers(1, 5))  # 4: an unknown recipe id
        rnames = recipes[(rid - 1) % 3]
        recipe = Recipe(1, rnames, tuple(INPUT_FIELDS[n] for n in rnames))
        body = recipe.pack_values({n: _value(INPUT_FIELDS[n], rng) for n in rnames})
        if rng.random() < 0.15:
            body = body[: int(rng.integers(0, len(body)))]  # a wrong size
        data = DataPackage(None if protocol == 1 else rid, body).pack()
        shape = rng.random()
        chunks = [data]
        if shape < 0.1:
            chunks = [data + data]  # two packages in one read
        elif shape < 0.2:
            k = int(rng.integers(1, len(data)))
            chunks = [data[:k], data[k:]]  # one package in two reads
        elif shape < 0.25:
            chunks = [b"\x00\x03S"]  # another message type (control package start)
        for chunk in chunks:
            # what the general path makes of these bytes, on a twin connection
            want = general.receive_data(chunk, 7)
            got = fast.input_values(chunk)
            if got is None:
                declined += 1
                assert fast.receive_data(chunk, 7) == want
            else:
                taken += 1
                assert want == [InputReceived(rid, got, 7)]
                assert type(got) is dict
            # both connections are in the same state again (a partial frame may be pending)
            assert fast._decoder.pending_bytes == general._decoder.pending_bytes
    if protocol == 1:
        assert taken == 0  # protocol 1 packages carry no recipe id: always the general path
    else:
        assert taken > 100 and declined > 50


def test_input_values_decline_while_a_partial_frame_is_pending() -> None:
    recipe_names = ("input_int_register_0", "input_double_register_0")
    conn = _connection(2, [recipe_names])
    recipe = conn.input_recipes[1]
    data = DataPackage(1, recipe.pack_values({recipe_names[0]: 11, recipe_names[1]: 0.5})).pack()
    assert conn.input_values(data) == {recipe_names[0]: 11, recipe_names[1]: 0.5}
    assert conn.receive_data(data[:2], 0) == []  # half a header waits
    assert conn.input_values(data) is None
    events = conn.receive_data(data[2:] + data, 5)
    assert [type(e) for e in events] == [InputReceived, InputReceived]


def test_servo_checker_cached_lists_are_its_arrays() -> None:
    robot = CONTROLLERS["e-series"].default_robot
    checker = ServoSetpointChecker(robot.max_joint_velocity, robot.joint_min, robot.joint_max)
    dt = CONTROLLERS["e-series"].control_period_s
    rng = np.random.default_rng(RNG_SEED)
    q = np.array(HOME_Q_RAD)
    checker.reset(q)
    cached = 0
    for k in range(2000):
        step = 0.3 if rng.random() < 0.03 else 1e-4  # some refused by the speed limit
        target = q + rng.normal(0, step, 6)
        if k % 500 == 250:
            checker.reset(target)
        if checker.check(tuple(target.tolist()), dt, tolerate_undone_steps=k % 2 == 0) is None:
            q = target
        lists = checker._last_lists
        if lists is not None:
            cached += 1
            assert lists == (checker._last_q.tolist(), checker._last_qd.tolist())  # type: ignore[union-attr]
    assert cached > 1000


def _reference_extra(cmd: int, values: dict[str, object]) -> dict[str, object] | None:
    """The loop ``UrRtdeControlScript.on_input`` ran before the layout table."""
    regs = [values.get(f"input_double_register_{i}") for i in range(11)]
    if None in regs[:6]:
        return None
    extra: dict[str, object] = {"setpoint": SETPOINT_KIND[cmd]}
    for key, r in zip(PARAMETER_NAMES.get(cmd, ()), regs[6:], strict=False):
        if r is not None:
            extra[key] = float(r)  # type: ignore[arg-type]
    return extra


def test_setpoint_layouts_record_what_the_parameter_loop_recorded() -> None:
    rng = np.random.default_rng(RNG_SEED)
    spec = CONTROLLERS["e-series"]
    for _ in range(300):
        sink = Sink()
        c = Controller(spec, sink)
        script = UrRtdeControlScript(c, sink, SCRIPT)  # no program: recorded, not executed
        cmd = int(rng.choice(sorted(SETPOINT_COMMANDS)))
        values: dict[str, object] = {"input_int_register_0": cmd}
        for i in range(11):
            if i >= 6 and rng.random() < 0.3 or i < 6 and rng.random() < 0.02:
                continue  # a recipe without this register
            values[f"input_double_register_{i}"] = float(rng.normal())
        want = _reference_extra(cmd, values)
        script.on_input(values, 42)
        if want is None:
            assert sink.commands == []
        else:
            assert len(sink.commands) == 1
            name, q, arrival, extra = sink.commands[0]
            assert (name, arrival) == (COMMAND_NAMES[cmd], 42)
            assert q == tuple(float(values[f"input_double_register_{i}"]) for i in range(6))  # type: ignore[arg-type]
            assert list(extra.items()) == list(want.items())  # same keys, same order


def test_servo_adopts_the_checkers_array_of_the_setpoint() -> None:
    spec = CONTROLLERS["e-series"]
    c = Controller(spec, MockJournal(NullRecorder()), spec.default_robot)
    c.start_program("test", lambda: True)
    assert c.servo(tuple(HOME_Q_RAD), c.dt_s)  # the stream's first: a new ServoTarget
    q: Any = tuple((np.array(HOME_Q_RAD) + 1e-4).tolist())
    assert c.servo(q, c.dt_s)
    assert isinstance(c.motion, ServoTarget)
    assert c.motion.q_target is c.safety.last_setpoint is c._checked_setpoint
    assert c.motion.q_target.dtype == np.float64 and c.motion.q_target.tolist() == list(q)
    c.tick(round(c.dt_s * 1e9))
    assert c.target_q.tolist() == list(q)
    assert not math.isnan(float(c.target_qd[0]))
    # a refused setpoint adopts nothing
    assert not c.servo(tuple((np.array(q) + 1.0).tolist()), c.dt_s)
    assert c.target_q.tolist() == list(q)


def _reference_apply_outputs(values: dict[str, object], package: dict[str, object]) -> float:
    """The output handling ``Controller.apply_inputs`` ran for every package before the
    shortcut (masks, analog outputs, speed slider); returns the speed fraction it set (or -1)."""
    from mocks.controller import _DIGITAL_OUTPUT_FIELDS

    values.update(package)
    bits = int(values["actual_digital_output_bits"])  # type: ignore[call-overload]
    for mask_name, level_name, shift in _DIGITAL_OUTPUT_FIELDS:
        mask = package.get(mask_name)
        if mask:
            mask_i = int(mask) << shift  # type: ignore[call-overload]
            level = int(package.get(level_name, 0)) << shift  # type: ignore[call-overload]
            bits = (bits & ~mask_i) | (level & mask_i)
    values["actual_digital_output_bits"] = bits
    values["actual_configurable_digital_output_bits"] = (bits >> 8) & 0xFF
    analog_mask = int(package.get("standard_analog_output_mask", 0))  # type: ignore[call-overload]
    for i in (0, 1):
        if analog_mask & (1 << i):
            values[f"standard_analog_output{i}"] = package[f"standard_analog_output_{i}"]
    fraction = -1.0
    if package.get("speed_slider_mask") == 1:
        f = float(package["speed_slider_fraction"])  # type: ignore[arg-type]
        if math.isfinite(f):
            fraction = min(max(f, 0.0), 1.0)
            values["target_speed_fraction"] = fraction
    return fraction


def test_register_only_packages_change_no_output_as_before() -> None:
    """Random packages, with and without output masks and the slider: the controller's values
    after each equal those of the handling every package used to get."""
    rng = np.random.default_rng(RNG_SEED)
    spec = CONTROLLERS["e-series"]
    c = Controller(spec, MockJournal(NullRecorder()), spec.default_robot)
    reference = dict(c.values)
    names = sorted(INPUT_FIELDS)
    shortcut = 0
    for k in range(400):
        chosen = list(rng.choice(names, size=int(rng.integers(1, 8)), replace=False))
        if rng.random() < 0.5:  # a register-only package, as a servo stream sends
            chosen = [n for n in chosen if "register" in n] or ["input_int_register_0"]
        package = {n: _value(INPUT_FIELDS[n], rng) for n in chosen}
        for mask in ("standard_analog_output_mask", "speed_slider_mask"):
            if mask in package:
                package[mask] = int(rng.integers(0, 4))
        if "speed_slider_mask" in package:
            package["speed_slider_fraction"] = float(rng.uniform(-0.5, 1.5))
        if "standard_analog_output_mask" in package:
            package["standard_analog_output_0"] = float(rng.normal())
            package["standard_analog_output_1"] = float(rng.normal())
        shortcut += all("register" in n for n in package)
        before = c.speed_fraction
        c.apply_inputs(package, k)
        fraction = _reference_apply_outputs(reference, package)
        assert c.values == reference
        assert c.speed_fraction == (before if fraction < 0 else fraction)
    assert shortcut > 100
