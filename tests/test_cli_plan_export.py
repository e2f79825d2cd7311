"""``urtraj plan`` and ``urtraj export`` end to end through ``main([...])``."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from planner.trajectory import CSV_COLUMNS, Trajectory
from urscript.file_rules import check_program_file_rules
from urscript.parser import parse_program
from urtraj.cli import main
from urtraj.sidecar import sidecar_path

PAPER_INTERVALS = "2.2541,1.6614,1.9075,1.6605,1.6165"


@pytest.fixture(scope="module")
def planned(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("plan")
    code = main(
        [
            "plan",
            "paper",
            "--out",
            str(out / "paper.csv"),
            "--summary",
            str(out / "summary.json"),
            "--figures",
            str(out / "figs"),
            "--quiet",
        ]
    )
    assert code == 0
    return out


def test_plan_writes_csv_sidecar_summary_and_figures(planned: Path) -> None:
    text = (planned / "paper.csv").read_text()
    assert text.splitlines()[0] == ",".join(CSV_COLUMNS)
    traj = Trajectory.from_csv_text(text)
    summary = json.loads((planned / "summary.json").read_text())
    for key in (
        "scenario",
        "total_time_s",
        "intervals_s",
        "optimizer",
        "feasibility",
        "feasible",
        "ratios",
        "binding",
        "evaluations",
        "wall_time_s",
        "ik_branch",
        "rate_hz",
    ):
        assert key in summary
    for key in (
        "joint_velocity",
        "joint_acceleration",
        "cartesian_velocity",
        "cartesian_acceleration",
        "position_range",
    ):
        assert summary["ratios"][key] <= 1.0
    assert summary["total_time_s"] <= 7.80 and summary["feasible"] is True
    assert traj.duration_s == pytest.approx(summary["total_time_s"], abs=1e-9)
    assert np.isclose(traj.t_s[1] - traj.t_s[0], 0.008)
    meta = json.loads(sidecar_path(planned / "paper.csv").read_text())
    assert meta["robot"] == "ur5" and meta["rate_hz"] == 125.0
    pngs = sorted(p.name for p in (planned / "figs").glob("*.png"))
    assert len(pngs) == 9 and pngs[0].startswith("fig04") and pngs[-1].startswith("fig12")
    assert all((planned / "figs" / p).stat().st_size > 10_000 for p in pngs)


def test_infeasible_intervals_exit_3_write_summary_but_no_trajectory(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code = main(
        [
            "plan",
            "paper",
            "--intervals",
            PAPER_INTERVALS,
            "--out",
            str(tmp_path / "t.csv"),
            "--summary",
            str(tmp_path / "s.json"),
            "--quiet",
        ]
    )
    assert code == 3
    err = capsys.readouterr().err
    assert "joint_acceleration axis 1 reaches 1.387" in err and "10.718 s" in err
    assert not (tmp_path / "t.csv").exists()
    summary = json.loads((tmp_path / "s.json").read_text())
    assert summary["feasible"] is False and summary["binding"]["constraint"] == "joint_acceleration"
    code = main(
        [
            "plan",
            "paper",
            "--intervals",
            PAPER_INTERVALS,
            "--out",
            str(tmp_path / "t.csv"),
            "--allow-infeasible",
            "--quiet",
        ]
    )
    assert code == 3 and (tmp_path / "t.csv").exists()


@pytest.mark.parametrize("form", ["compact", "literal"])
def test_export_urscript_obeys_file_rules_and_parses(
    planned: Path, tmp_path: Path, form: str
) -> None:
    prog = tmp_path / "p.script"
    assert _export(planned / "paper.csv", prog, "--form", form) == 0
    text = prog.read_text(encoding="ascii")
    check_program_file_rules(text)
    parse_program(text)
    assert "# limits: sidecar paper.meta.json, every sample re-checked" in text


def _write_csv(path: Path, traj: Trajectory) -> None:
    path.write_text(traj.to_csv_text())


def test_export_refuses_a_trajectory_over_its_limits(
    planned: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    traj = Trajectory.from_csv_text((planned / "paper.csv").read_text())
    fast = Trajectory(traj.t_s * 0.5, traj.q_rad, traj.qd_rad_s * 2, traj.qdd_rad_s2 * 4, traj.pose)
    _write_csv(tmp_path / "fast.csv", fast)
    prog = tmp_path / "p.script"
    # sampled every 4 ms (no sidecar: the paper's says 125 Hz, test_sidecar.py refuses that
    # pair as bad input): refused for the CB3's 8 ms period
    assert _export(tmp_path / "fast.csv", prog) == 3
    assert "0.004 s" in capsys.readouterr().err and not prog.exists()
    # same samples re-timed to 8 ms but with a doctored position jump: the q steps are caught
    q = traj.q_rad.copy()
    q[100:, 0] += 0.05
    _write_csv(
        tmp_path / "jump.csv", Trajectory(traj.t_s, q, traj.qd_rad_s, traj.qdd_rad_s2, traj.pose)
    )
    (tmp_path / "jump.meta.json").write_text(sidecar_path(planned / "paper.csv").read_text())
    assert _export(tmp_path / "jump.csv", prog) == 3
    err = capsys.readouterr().err
    # the velocity columns are fine; the step of q between samples 99 and 100 is not
    assert "joint 1 velocity (finite difference)" in err and "rad/s" in err
    assert "sample 100" in err
    assert not prog.exists()
    assert _export(tmp_path / "jump.csv", prog, "--force") == 0
    assert "re-check skipped" in prog.read_text()


def test_export_bad_files_and_parameters_exit_2(
    planned: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    good = (planned / "paper.csv").read_text().splitlines()
    prog = tmp_path / "p.script"
    cases = {
        "nan.csv": "\n".join(
            good[:5] + [good[5].replace(good[5].split(",")[3], "nan", 1)] + good[6:]
        ),
        "columns.csv": "\n".join([good[0].replace("q1_rad", "q1_deg")] + good[1:]),
        "uneven.csv": "\n".join(good[:3] + good[4:]),
    }
    for name, text in cases.items():
        (tmp_path / name).write_text(text + "\n")
        code = _export(tmp_path / name, prog)
        err = capsys.readouterr().err
        assert code == 2, (name, err)
        assert err.startswith("urtraj: error: ") and err.count("\n") == 1 and not prog.exists()
    assert _export(planned / "paper.csv", prog, "--gain", "5000") == 2
    assert "gain 5000" in capsys.readouterr().err and not prog.exists()
    assert _export(planned / "paper.csv", prog, "--lookahead-s", "0.5") == 2
    assert "0.5 s" in capsys.readouterr().err and not prog.exists()
    assert _export(tmp_path / "none.csv", prog) == 2


def _export(trajectory: Path, prog: Path, *extra: str, controller: str = "cb3") -> int:
    """``urtraj export urscript TRAJ --controller C --out PROG [extra]``."""
    args = ["export", "urscript", str(trajectory), "--controller", controller, "--out", str(prog)]
    return main([*args, *extra])


def test_export_rtde_program(tmp_path: Path) -> None:
    prog = tmp_path / "r.script"
    assert main(["export", "rtde-program", "--controller", "e-series", "--out", str(prog)]) == 0
    check_program_file_rules(prog.read_text())
    # the look-ahead program the register streamer uploads (issue 12), 0.8 s of buffer
    from urscript.lookahead_program import render_lookahead_program

    assert prog.read_text() == render_lookahead_program(controller="e-series", capacity=400)
    assert main(["export", "rtde-program", "--controller", "cb3", "--out", str(prog),
                 "--lookahead-samples", "40", "--register-base", "30"]) == 0  # fmt: skip
    text = prog.read_text()
    assert text == render_lookahead_program(controller="cb3", capacity=40, register_base=30)
    assert "# buffer: 40 setpoints" in text and "output_int_register_35 (1 plan" in text
    for bad in (["--lookahead-samples", "1"], ["--lookahead-samples", "1001"]):
        prog.unlink(missing_ok=True)
        assert main(["export", "rtde-program", "--controller", "cb3", "--out", str(prog),
                     *bad]) == 2  # fmt: skip
        assert not prog.exists()
    assert (
        main(
            [
                "export",
                "rtde-program",
                "--controller",
                "cb3",
                "--out",
                str(prog),
                "--register-base",
                "46",
            ]
        )
        == 2
    )
