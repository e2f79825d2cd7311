"""The collision world travels with the trajectory: the sidecar carries it, export and stream
re-check the clearance of every sample, and the mock (``--world``) protective-stops a target
that brings the arm into an obstacle."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from drivers.stream.preflight import check_run
from drivers.wire.mcap_reader import read_commands, read_messages
from drivers.wire.mcap_records import EVENTS_TOPIC
from planner.collision import ClearanceViolated
from planner.plan import candidate_branches
from planner.scenario import load_scenario
from planner.trajectory import Trajectory
from tests.mockproc import play_to_end, running_mock
from urtraj.cli import main
from urtraj.sidecar import read_sidecar, sidecar_path
from urtraj.trajectory_files import load_trajectory

CELL = Path(__file__).parent.parent / "planner" / "scenarios" / "paper-cell.toml"
PAPER = CELL.with_name("paper.toml")


@pytest.fixture(scope="module")
def planned(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """paper-cell planned (collision-free) and paper planned (collides in that cell), each
    exported as a servoj program. paper is planned on the arm configuration of the cell (the
    branch of its start configuration), which the cell was laid out around, whatever branch
    paper takes on its own among its tied ones (planner.plan.branch_preference)."""
    root = tmp_path_factory.mktemp("cell")
    branch = candidate_branches(load_scenario("paper-cell"))[0].index
    paper = root / "paper.toml"
    paper.write_text(
        PAPER.read_text().replace('model = "ur5"', f'model = "ur5"\nik_branch = {branch}', 1)
    )
    out = {}
    for name, source in (("paper-cell", "paper-cell"), ("paper", str(paper))):
        csv = root / f"{name}.csv"
        assert main(["plan", source, "--out", str(csv), "--quiet"]) == 0
        prog = root / f"{name}.script"
        assert (
            main(["export", "urscript", str(csv), "--controller", "cb3", "--out", str(prog)]) == 0
        )
        out[name], out[f"{name}.script"] = csv, prog
    return out


def test_sidecar_carries_the_world(planned: dict[str, Path]) -> None:
    side = read_sidecar(planned["paper-cell"])
    assert side is not None and side.world is not None
    names = [o.name for o in side.world.obstacles]
    assert names == ["table", "camera housing", "pipe"]
    assert side.world.clearance_m == pytest.approx(0.010)
    loaded = load_trajectory(planned["paper-cell"], None)
    assert loaded.limits.collision is not None
    assert read_sidecar(planned["paper"]) is not None
    assert read_sidecar(planned["paper"]).world is None  # type: ignore[union-attr]


HIT = ("camera housing", "pipe")
"""The obstacles of paper-cell that the paper plan goes into."""


def _with_world(planned: dict[str, Path], tmp_path: Path) -> Path:
    """The paper trajectory with paper-cell's world in its sidecar (a colliding file)."""
    csv = tmp_path / "colliding.csv"
    csv.write_text(planned["paper"].read_text())
    meta = json.loads(sidecar_path(planned["paper"]).read_text())
    meta["collision"] = json.loads(sidecar_path(planned["paper-cell"]).read_text())["collision"]
    sidecar_path(csv).write_text(json.dumps(meta))
    return csv


def test_export_and_stream_recheck_the_clearance(
    planned: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    csv = _with_world(planned, tmp_path)
    prog = tmp_path / "colliding.script"
    assert main(["export", "urscript", str(csv), "--controller", "cb3", "--out", str(prog)]) == 3
    err = capsys.readouterr().err
    # the paper plan goes into both the camera housing and the pipe; the deepest is named
    assert any(f"/ {name}" in err for name in HIT) and "clearance is 10 mm" in err
    assert err.count("\n") == 1
    assert not prog.exists()
    loaded = load_trajectory(csv, None)
    with pytest.raises(ClearanceViolated) as info:
        check_run(loaded.trajectory, loaded.limits, loaded.controller)
    assert info.value.pair.split(" / ")[1] in HIT
    # --force skips it, as every other re-check
    check_run(loaded.trajectory, loaded.limits, loaded.controller, force=True)
    # the collision-free plan passes
    ok = load_trajectory(planned["paper-cell"], None)
    check_run(ok.trajectory, ok.limits, ok.controller)


def test_sidecar_world_for_another_arm_is_refused(
    planned: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    csv = tmp_path / "other.csv"
    csv.write_text(planned["paper-cell"].read_text())
    meta = json.loads(sidecar_path(planned["paper-cell"]).read_text())
    meta["collision"]["robot"] = "ur10"
    sidecar_path(csv).write_text(json.dumps(meta))
    assert (
        main(
            [
                "export",
                "urscript",
                str(csv),
                "--controller",
                "cb3",
                "--out",
                str(tmp_path / "x.script"),
            ]
        )
        == 2
    )
    err = capsys.readouterr().err
    assert "collision.robot" in err and "ur10" in err


def _replay(program: Path, record: Path) -> None:
    with running_mock("--world", str(CELL), "--record", str(record)) as mock:
        play_to_end(mock, program.read_text())


def _stops(record: Path) -> list[str]:
    rec = read_messages(record, [EVENTS_TOPIC])
    return [m.message["message"] for m in rec.messages if m.message["name"] == "protective_stop"]


def test_mock_with_the_world_replays_the_cell_plan_and_stops_the_colliding_one(
    planned: dict[str, Path], tmp_path: Path
) -> None:
    ok, bad = tmp_path / "ok.mcap", tmp_path / "bad.mcap"
    _replay(planned["paper-cell.script"], ok)
    traj = Trajectory.from_csv_text(planned["paper-cell"].read_text())
    servo = [c for c in read_commands(ok) if c.command == "servoj"]
    assert len(servo) == traj.n_samples
    assert np.max(np.abs(np.array([c.q_rad for c in servo]) - traj.q_rad)) <= 1e-9
    assert _stops(ok) == []
    _replay(planned["paper.script"], bad)
    stops = _stops(bad)
    assert len(stops) == 1 and "collision with the cell" in stops[0], stops
    assert "camera housing" in stops[0]


def test_mock_world_errors_are_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from mocks.cli import main as mock_main

    assert mock_main(["--world", str(tmp_path / "none.toml"), "--duration-s", "0.1"]) == 2
    assert "--world" in capsys.readouterr().err
    plain = Path(__file__).parent.parent / "planner" / "scenarios" / "paper.toml"
    assert mock_main(["--world", str(plain), "--duration-s", "0.1"]) == 2
    assert "no [[obstacle]]" in capsys.readouterr().err
