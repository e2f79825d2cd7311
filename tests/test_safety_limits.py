"""The safety page's limits as constraints (issue 9): ``[limits.safety] tcp_speed_mm_s``,
``elbow_speed_mm_s`` and ``stopping_time_s``.

Every plan is checked independently from its joint samples: pinocchio's forward kinematics of
the arm (TCP frame ``tool0``, the flange and the elbow, which is joint 3's frame origin)
differentiated over the sample period, and the joint speeds against the stopping bound.
"""

from __future__ import annotations

import json
import math
from importlib import resources
from pathlib import Path

import numpy as np
import pytest

from planner.check import JointLimits, check_trajectory
from planner.options import PlanOptions
from planner.pin_model import build_model
from planner.plan import PlanResult, plan
from planner.robot import RobotModel
from planner.safety import SafetyLimits
from planner.safety_check import SafetyLimitExceeded
from planner.scenario import parse_scenario
from urtraj.cli import main

PAPER_TOOL = (resources.files("planner") / "scenarios" / "paper-tool.toml").read_text()
#: Relative slack of the independent checks: the planner certifies on a dense grid, the
#: finite differences are chords of the arcs (never longer), so only rounding is left.
SLACK = 1e-6


def _with_safety(lines: str, text: str = PAPER_TOOL) -> str:
    return text + "\n[limits.safety]\n" + lines + "\n"


def _pin_points(robot: RobotModel, q: np.ndarray) -> np.ndarray:
    """(N, 3, 3): TCP, flange and elbow positions of joints (N, 6), through pinocchio."""
    import pinocchio as pin

    model, data, tool = build_model(robot)
    flange = model.frames[tool].parentJoint  # joint 6
    to_flange = _flange_from_joint6(robot)
    out = np.empty((q.shape[0], 3, 3))
    for k, x in enumerate(q):
        pin.framesForwardKinematics(model, data, x)
        out[k, 0] = data.oMf[tool].translation
        out[k, 1] = (data.oMi[flange] * to_flange).translation
        out[k, 2] = data.oMi[3].translation  # joint 3's origin: the elbow
    return out


def _flange_from_joint6(robot: RobotModel):  # type: ignore[no-untyped-def]
    """The flange in joint 6's frame: the tool0 frame without the TCP."""
    import pinocchio as pin

    model, _, tool = build_model(robot.with_tcp((0.0,) * 6))
    placement: pin.SE3 = model.frames[tool].placement
    return placement


def _independent_speeds(result: PlanResult) -> np.ndarray:
    """(N - 1, 3) speeds m/s of TCP, flange, elbow between consecutive samples (pinocchio)."""
    traj = result.trajectory
    points = _pin_points(result.scenario.robot, traj.q_rad)
    return np.linalg.norm(np.diff(points, axis=0), axis=-1) / traj.sample_period_s


@pytest.fixture(scope="module")
def tcp_bound() -> PlanResult:
    return plan(parse_scenario(_with_safety("tcp_speed_mm_s = 100"), source="tcp.toml"))


@pytest.fixture(scope="module")
def elbow_bound() -> PlanResult:
    return plan(parse_scenario(_with_safety("elbow_speed_mm_s = 50"), source="elbow.toml"))


@pytest.fixture(scope="module")
def stop_bound() -> PlanResult:
    return plan(parse_scenario(_with_safety("stopping_time_s = 0.1"), source="stop.toml"))


def test_tcp_speed_binds_and_holds_at_tcp_and_flange(tcp_bound: PlanResult) -> None:
    r = tcp_bound
    assert r.feasible
    assert (r.binding.constraint, r.binding.axis) == ("tcp_speed", 0)  # at the TCP
    assert r.binding.ratio == pytest.approx(1.0, abs=2e-3)
    speeds = _independent_speeds(r)
    assert speeds[:, 0].max() <= 0.1 * (1 + SLACK)
    assert speeds[:, 1].max() <= 0.1 * (1 + SLACK)  # the flange too
    assert speeds[:, 0].max() > 0.099  # it is the limit that binds, not slack
    # without the limit the same cell moves faster
    assert r.total_time_s > plan(parse_scenario(PAPER_TOOL, source="p.toml")).total_time_s + 1


def test_elbow_speed_binds_and_holds(elbow_bound: PlanResult) -> None:
    r = elbow_bound
    assert r.feasible and r.binding.constraint == "elbow_speed"
    speeds = _independent_speeds(r)
    assert 0.0495 < speeds[:, 2].max() <= 0.05 * (1 + SLACK)


def test_stopping_time_bounds_every_joint_speed(stop_bound: PlanResult) -> None:
    r = stop_bound
    assert r.feasible and r.binding.constraint == "stopping_time"
    accel = r.scenario.limits.joint_acceleration_rad_s2
    traj = r.trajectory
    fd = np.abs(np.diff(traj.q_rad, axis=0)) / traj.sample_period_s
    # a stop at the plan's acceleration limits from every sample takes at most 0.1 s
    assert np.max(np.abs(traj.qd_rad_s) / accel) <= 0.1 * (1 + SLACK)
    assert np.max(fd / accel) <= 0.1 * (1 + SLACK)
    assert np.max(np.abs(traj.qd_rad_s) / accel) > 0.099


def test_binding_report_names_the_safety_limit(
    tcp_bound: PlanResult, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    s = tcp_bound.summary()
    assert s["binding"]["constraint"] == "tcp_speed"
    assert set(s["ratios"]) >= {"tcp_speed"} and len(s["ratios_per_axis"]["tcp_speed"]) == 2
    assert s["limits"]["safety"] == {"tcp_speed_m_s": 0.1, "elbow_speed_m_s": None,
                                     "stopping_time_s": None}  # fmt: skip
    scen = tmp_path / "cell.toml"
    scen.write_text(_with_safety("tcp_speed_mm_s = 100"))
    out = tmp_path / "t.csv"
    assert main(["plan", str(scen), "--out", str(out)]) == 0
    assert "binding: tcp_speed axis 1" in capsys.readouterr().out


def test_hull_mode_certifies_the_safety_limits_too() -> None:
    text = _with_safety("tcp_speed_mm_s = 100\nelbow_speed_mm_s = 60\nstopping_time_s = 0.2")
    r = plan(parse_scenario(text, source="all.toml"), PlanOptions(feasibility="hull"))
    assert r.feasible
    speeds = _independent_speeds(r)
    assert speeds[:, :2].max() <= 0.1 * (1 + SLACK) and speeds[:, 2].max() <= 0.06 * (1 + SLACK)


def test_the_recheck_refuses_samples_above_a_safety_limit(tcp_bound: PlanResult) -> None:
    traj, robot = tcp_bound.trajectory, tcp_bound.scenario.robot
    limits = tcp_bound.scenario.limits
    ok = JointLimits.for_robot(robot, limits)
    check_trajectory(traj, ok)  # as planned: passes
    tighter = JointLimits(ok.velocity_rad_s, ok.acceleration_rad_s2, ok.position_min_rad,
                          ok.position_max_rad, "test", SafetyLimits(tcp_speed_m_s=0.09),
                          robot)  # fmt: skip
    with pytest.raises(SafetyLimitExceeded) as info:
        check_trajectory(traj, tighter)
    err = info.value
    assert (err.constraint, err.where, err.how) == ("tcp_speed", "TCP", "velocity")
    assert err.value == pytest.approx(0.1, rel=2e-3) and err.limit == 0.09
    shown = f"tcp_speed at the TCP (velocity) {err.value:.6g} m/s exceeds the safety limit 0.09"
    assert shown in str(err)
    assert f"t = {traj.t_s[err.sample]:.3f} s" in str(err)
    # the elbow and the stopping bound are re-checked too
    for safety, name in ((SafetyLimits(elbow_speed_m_s=0.01), "elbow_speed"),
                         (SafetyLimits(stopping_time_s=0.01), "stopping_time")):  # fmt: skip
        lim = JointLimits(ok.velocity_rad_s, ok.acceleration_rad_s2, ok.position_min_rad,
                          ok.position_max_rad, "test", safety, robot)  # fmt: skip
        with pytest.raises(SafetyLimitExceeded, match=name):
            check_trajectory(traj, lim)


def test_export_refuses_a_sidecar_safety_limit_the_samples_break(
    tcp_bound: PlanResult, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    scen = tmp_path / "cell.toml"
    scen.write_text(_with_safety("tcp_speed_mm_s = 100"))
    csv = tmp_path / "t.csv"
    assert main(["plan", str(scen), "--out", str(csv), "--quiet"]) == 0
    prog = tmp_path / "p.script"
    args = ["export", "urscript", str(csv), "--controller", "cb3", "--out", str(prog)]
    assert main(args) == 0 and prog.exists()
    prog.unlink()
    meta = tmp_path / "t.meta.json"
    data = json.loads(meta.read_text())
    data["limits"]["safety"]["tcp_speed_m_s"] = 0.08
    meta.write_text(json.dumps(data))
    capsys.readouterr()
    assert main(args) == 3
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "tcp_speed at the TCP" in err and "0.08 m/s" in err
    assert not prog.exists()


@pytest.mark.parametrize(
    ("line", "shown"),
    [
        ("tcp_speed_mm_s = -250", "-250 mm/s: must be finite and positive"),
        ("tcp_speed_mm_s = 0", "0 mm/s: must be finite and positive"),
        ("elbow_speed_mm_s = nan", "nan mm/s: must be finite and positive"),
        ("elbow_speed_mm_s = inf", "inf mm/s: must be finite and positive"),
        ("tcp_speed_mm_s = 6000", "6000 mm/s: is above 5000 mm/s"),
        ("elbow_speed_mm_s = 5001", "5001 mm/s: is above 5000 mm/s"),
        ("stopping_time_s = -0.1", "-0.1 s: must be finite and positive"),
        ("stopping_time_s = inf", "inf s: must be finite and positive"),
        ("stopping_time_s = 'fast'", "wrong type (str)"),
        ("stop_time_s = 0.3", "unknown key"),
    ],
)
def test_bad_safety_values_exit_2_naming_key_value_and_unit(
    line: str, shown: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    scen = tmp_path / "bad.toml"
    scen.write_text(_with_safety(line))
    out = tmp_path / "t.csv"
    assert main(["plan", str(scen), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    key = line.split(" =")[0]
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert f"key limits.safety.{key}" in err and shown in err and str(scen) in err, err
    assert not out.exists()


def test_sidecar_keeps_the_safety_limits_and_refuses_bad_ones(tmp_path: Path) -> None:
    from urtraj.sidecar import SidecarError, parse_sidecar, sidecar_content

    r = plan(parse_scenario(_with_safety("stopping_time_s = 0.5"), source="s.toml"))
    content = sidecar_content(r)
    back = parse_sidecar(json.dumps(content), path=tmp_path / "t.meta.json")
    assert back.limits.safety == SafetyLimits(stopping_time_s=0.5)
    for bad, shown in ((-1.0, "must be finite and positive"), (6.0, "above 5 m/s"),
                       ("x", "is not a number")):  # fmt: skip
        content["limits"]["safety"] = {"tcp_speed_m_s": bad}
        with pytest.raises(SidecarError, match="limits.safety.tcp_speed_m_s") as info:
            parse_sidecar(json.dumps(content), path=tmp_path / "t.meta.json")
        assert shown in str(info.value)
    assert math.isfinite(back.total_time_s)


def test_a_calibrated_plan_is_rechecked_on_its_calibrated_arm(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from planner.calibration import ArmCalibration, format_calibration_toml

    rng = np.random.default_rng(11)
    cal = ArmCalibration("ur5", *(tuple(rng.uniform(-s, s, 6)) for s in (4e-3, 4e-3, 3e-3, 3e-3)))
    (tmp_path / "cal.toml").write_text(format_calibration_toml(cal))
    scen = tmp_path / "cell.toml"
    scen.write_text(_with_safety("tcp_speed_mm_s = 100\nelbow_speed_mm_s = 60").replace(
        "payload_kg = 2.0", 'payload_kg = 2.0\ncalibration = "cal.toml"'))  # fmt: skip
    csv = tmp_path / "t.csv"
    assert main(["plan", str(scen), "--out", str(csv), "--quiet"]) == 0
    meta = tmp_path / "t.meta.json"
    data = json.loads(meta.read_text())
    assert data["calibration_checksum"] == cal.checksum
    assert data["calibration_deltas"]["delta_d_m"] == list(cal.delta_d_m)
    prog = tmp_path / "p.script"
    args = ["export", "urscript", str(csv), "--controller", "cb3", "--out", str(prog)]
    assert main(args) == 0  # the samples, at the limit on the calibrated arm, pass there
    data["calibration_deltas"]["delta_d_m"][1] += 1e-4  # deltas of another table
    meta.write_text(json.dumps(data))
    capsys.readouterr()
    assert main(args) == 2
    err = capsys.readouterr().err
    assert "key calibration_deltas" in err and "checksum" in err and err.count("\n") == 1
