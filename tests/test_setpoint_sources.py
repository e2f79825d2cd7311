"""Setpoint sources (issue 12): a program names the source of what it commands (plan sample,
extrapolation, stop ramp), the mock records holds, and compare classifies every recorded command
by its source; a stop ramp is reported after its sample, neither extra nor paired."""

from __future__ import annotations

import numpy as np
import pytest

from drivers.analysis.compare import MAX_LISTED_RUNS, compare
from drivers.wire.mcap_records import SETPOINT_SOURCE_KEY, SETPOINT_SOURCES, CommandRecord
from mocks.script_host import _source_name
from planner.robot import UR5
from urscript.lookahead_program import LookaheadRegisters, render_lookahead_program
from urscript.rtde_program import RtdeRegisters, render_rtde_program
from urscript.setpoint_source import SetpointSource, declared_source_register

HOME = np.array([0.0, -np.pi / 2, np.pi / 2, -np.pi / 2, -np.pi / 2, 0.0])
PERIOD_S = 0.008
PERIOD_NS = 8_000_000


@pytest.mark.parametrize("base", [0, 24, 42])
def test_the_programs_declare_their_setpoint_source_register(base: int) -> None:
    text = render_lookahead_program(controller="cb3", capacity=10, register_base=base)
    assert declared_source_register(text) == LookaheadRegisters(base).source == base + 5
    assert f"write_output_integer_register({base + 5}, 3)" in text  # before the ramp
    if base <= 40:
        text = render_rtde_program(controller="e-series", register_base=base)
        assert declared_source_register(text) == RtdeRegisters(base).source_output_int_register
    assert declared_source_register("def p():\n  # setpoint source: 3\n  sync()\nend\n") is None


def test_the_recorded_names_are_the_recordings_vocabulary() -> None:
    assert {s.recorded_name for s in SetpointSource} <= set(SETPOINT_SOURCES)
    assert [_source_name(int(s)) for s in SetpointSource] == ["plan", "extrapolation",
                                                              "stop_ramp"]  # fmt: skip
    assert _source_name(0) == "" and _source_name(9) == "code 9"


def _cmd(q: np.ndarray, k: int, source: str = "", name: str = "servoj") -> CommandRecord:
    extra = {SETPOINT_SOURCE_KEY: source} if source else {}
    return CommandRecord(name, tuple(float(v) for v in q), 1_000 + k * PERIOD_NS, extra=extra)


def test_every_command_is_classified_by_its_source() -> None:
    plan = HOME + np.outer(np.arange(10) * 1e-3, np.ones(6))
    commands = [_cmd(plan[k], k, "plan") for k in range(5)]  # ticks 0-4: samples 0-4
    commands.append(_cmd(plan[4] + 5e-4, 5, "extrapolation"))  # tick 5: over a late sample 5
    commands.append(_cmd(plan[5], 6, "plan"))
    commands.append(_cmd(plan[5], 7))  # undeclared, a repeat: no planned sample, an extra
    commands.append(_cmd(plan[6], 9))  # tick 8 is a hold
    ramp = plan[6] + np.outer([0.8e-3, 1.4e-3, 1.6e-3], np.ones(6))
    commands += [_cmd(q, 10 + i, "stop_ramp") for i, q in enumerate(ramp)]  # ticks 10-12
    holds = np.array([1_000 + 8 * PERIOD_NS, 1_000 + 20 * PERIOD_NS], dtype=np.int64)
    result = compare(plan, commands[::-1], UR5, PERIOD_S, holds_ns=holds)  # any arrival order
    assert result["source_counts"] == {"plan": 7, "hold": 1, "extrapolation": 1,
                                       "stop_ramp": 3, "extra": 1}  # fmt: skip
    # the ramp is neither extra nor paired: the samples after sample 6 are missing
    assert result["extra_setpoints"] == 2 and result["missing"] == 3
    assert result["missing_sample_ranges"] == [[7, 9]]
    assert result["commanded_setpoints"] == 9 and result["max_joint_error_rad"] == 0.0
    assert result["holds"] == 1  # the hold after the ramp is no stall of the stream
    runs = [(r["source"], r["commands"]) for r in result["source_runs"]]
    assert runs == [("plan", 5), ("extrapolation", 1), ("plan", 1), ("extra", 1), ("hold", 1),
                    ("plan", 1), ("stop_ramp", 3)]  # fmt: skip
    assert result["source_runs"][3]["after_sample"] == 5
    assert result["max_extra_distance_rad"] == pytest.approx(5e-4, abs=1e-15)  # the extrapolation
    assert result["source_runs"][0] == {"source": "plan", "commands": 5, "t_s": 0.0,
                                        "first_sample": 0, "last_sample": 4}  # fmt: skip
    assert result["source_runs"][1]["after_sample"] == 4
    assert result["source_runs_complete"] is True
    assert result["stop_ramps"] == [{"after_sample": 6, "setpoints": 3, "t_s": 10 * PERIOD_S}]
    assert result["sources_text"] == (
        "setpoints: 7 plan samples, 1 holds, 1 extrapolations, "
        "1 other extras; stop ramp (3 setpoints) after sample 6"
    )


def test_an_undeclared_stream_is_plan_samples_and_extras() -> None:
    plan = HOME + np.outer(np.arange(6) * 1e-3, np.ones(6))
    commands = [_cmd(plan[k], k, name="servoJ") for k in range(6)]
    result = compare(plan, commands, UR5, PERIOD_S)
    assert result["source_counts"] == {"plan": 6, "hold": 0, "extrapolation": 0, "stop_ramp": 0,
                                       "extra": 0}  # fmt: skip
    assert result["stop_ramps"] == [] and result["sources_text"].endswith(", no stop ramp")
    assert result["holds"] is None


def test_many_runs_are_counted_completely_and_listed_up_to_the_limit() -> None:
    n = MAX_LISTED_RUNS + 50
    plan = HOME + np.outer(np.arange(n) * 1e-3, np.ones(6))
    commands = [_cmd(plan[k], 2 * k) for k in range(n)]
    holds = 1_000 + (2 * np.arange(n - 1) + 1) * PERIOD_NS  # a hold between every two samples
    result = compare(plan, commands, UR5, PERIOD_S, holds_ns=holds.astype(np.int64))
    assert result["source_counts"]["plan"] == n and result["source_counts"]["hold"] == n - 1
    assert len(result["source_runs"]) == MAX_LISTED_RUNS
    assert result["source_runs_complete"] is False
