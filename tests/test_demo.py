"""The demo end to end (:func:`urtraj.demo.run_demo`): plan, export, mock, three runs,
comparisons (about 40 s)."""

from __future__ import annotations

import json
import time
from pathlib import Path

import pytest

from urtraj.demo import run_demo, servoj_max_lost

from .mockproc import TIMEOUT_UNIT_S
from .report_helpers import page_data

DEMO_BUDGET_S = 60.0


@pytest.mark.timeout(int(30 * TIMEOUT_UNIT_S))
def test_demo_runs_all_three_ways(tmp_path: Path) -> None:
    out = tmp_path / "demo"
    started = time.monotonic()
    outcome = run_demo(out)
    wall_s = time.monotonic() - started
    print("\n".join(outcome.table))
    summary = json.loads((out / "summary.json").read_text())
    assert outcome.passed, outcome.failures
    assert wall_s < DEMO_BUDGET_S * TIMEOUT_UNIT_S / 5.0
    assert summary["total_time_s"] < wall_s
    n_samples = len((out / "paper.csv").read_text().splitlines()) - 1
    lost = summary["servoj"]["missing"]  # overwritten in the controller: the PC sent late
    assert lost <= servoj_max_lost(n_samples) == 4
    assert (lost > 0) == any(w.startswith("servoj: ") and "never executed" in w
                             for w in outcome.warnings)  # fmt: skip
    for way, max_err in (("servoj", 1e-9), ("program", 1e-9), ("registers", 1e-6)):
        c = summary[way]
        assert c["planned_setpoints"] == n_samples, (way, c)
        assert c["missing"] == (lost if way == "servoj" else 0), (way, c)
        assert c["max_joint_error_rad"] <= max_err
        assert (out / f"{way}.mcap").stat().st_size > 0
        assert (out / "figures" / way / "joints.png").exists()
        assert c["tracking_max_error_rad"] < 0.05
    assert abs(summary["servoj"]["period_p50_s"] - 0.008) < 0.001
    assert (out / "paper_servoj.script").read_text().startswith("def urtraj_paper():")
    assert (out / "paper.meta.json").exists() and (out / "mock.mcap").exists()
    report = out / "report.html"
    assert outcome.report_path == report and report.exists()
    data = page_data(report.read_text())
    ways = ("servoj", "registers", "program")
    assert [run["title"] for run in data["runs"]] == [f"{w} (controller side)" for w in ways]
    for way, run in zip(ways, data["runs"], strict=True):  # each way's window, its events too
        rows = dict(run["summary"])
        assert rows["planned setpoints"] == str(n_samples), rows
        assert rows["missing"] == str(summary[way]["missing"]), rows
        assert {"controller", "client"} <= {e["source"] for e in run["events"]}
    assert data["plan"]["binding"]["text"].endswith("(plan summary)")
    layout = json.loads((out / "foxglove-layout.json").read_text())
    assert "3D!urtraj" in layout["configById"]
