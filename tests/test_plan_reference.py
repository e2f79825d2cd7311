"""The exact optimizer against the recorded durations of the previous one.

``benchmarks/plan_reference.json`` holds T of the optimizer as it was before issue 13 (SLSQP
over the log-ratios, global maxima, commit fe026f5) for every bundled scenario and a seeded
held-out set of random reachable UR5 scenarios with their key poses
(``benchmarks/plan_reference.py`` made it). The bundled scenarios must keep their T within
1 ms; a held-out scenario must not get a T longer than the recorded one beyond 0.1 %. Every
result is checked sample by sample. This is the fast subset (up to 10 key poses); the
benchmark compares all of them.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from planner.plan import plan
from planner.scenario import load_scenario, parse_scenario
from tests.helpers import assert_every_sample_within_limits, scenario_toml

REFERENCE = Path(__file__).resolve().parents[1] / "benchmarks" / "plan_reference.json"
DATA: dict[str, Any] = json.loads(REFERENCE.read_text())
HELD_OUT_FAST = [e for e in DATA["held_out"] if e["key_poses"] <= 10]


@pytest.mark.parametrize("name", ["paper", "paper-tool", "paper-smooth"])
def test_bundled_scenarios_keep_their_duration(name: str) -> None:
    scenario = load_scenario(name)
    result = plan(scenario)
    assert result.feasible
    assert abs(result.total_time_s - DATA["bundled"][name]["exact"]["T_s"]) <= 1e-3
    assert_every_sample_within_limits(result.trajectory, scenario)


@pytest.mark.parametrize("entry", HELD_OUT_FAST, ids=[e["name"] for e in HELD_OUT_FAST])
def test_held_out_scenarios_are_not_slower(entry: dict[str, Any]) -> None:
    poses = np.array(entry["poses_mm_rotvec"])
    text = scenario_toml(poses, name=entry["name"], extra=f"ik_branch = {entry['ik_branch']}")
    scenario = parse_scenario(text, source=entry["name"])
    result = plan(scenario)
    assert result.feasible
    assert result.total_time_s <= entry["exact"]["T_s"] * 1.001
    assert_every_sample_within_limits(result.trajectory, scenario)


def test_the_reference_covers_every_bundled_scenario_and_optimizer() -> None:
    from planner.scenario import bundled_scenarios, load_scenario

    # a scenario with a collision world is planned by the avoidance stage, which came after the
    # reference's optimizer (fe026f5): there is no "today's T" to hold it to
    with_world = {n for n in bundled_scenarios() if load_scenario(n).world is not None}
    assert with_world == {"paper-cell"}
    assert set(DATA["bundled"]) == set(bundled_scenarios()) - with_world
    for runs in DATA["bundled"].values():
        assert set(runs) == {"exact", "ga", "smooth"}
        assert all("T_s" in r for r in runs.values())
    assert len(DATA["held_out"]) == 20 and all("T_s" in e["exact"] for e in DATA["held_out"])
