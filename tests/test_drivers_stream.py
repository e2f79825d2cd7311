"""The three ways of running a trajectory, each against the mock as its own process.

Trajectories start at the mock's home joints (no approach) and last 2 s, so each run takes a
few seconds. ``urtraj stream`` runs in a subprocess (ur_rtde must not share a process with the
mock, and the CLI is what users run).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from drivers.analysis.compare import compare, load_run
from drivers.wire.mcap_reader import read_commands, read_messages

from .mockproc import TIMEOUT_UNIT_S, running_mock
from .test_drivers_helpers import (
    HOME_Q_RAD,
    PERIODS_S,
    ROBOTS,
    run_urtraj,
    smooth_trajectory,
    with_step,
    write_csv,
)


def stream_and_compare(tmp_path: Path, way: str, controller: str) -> tuple[dict, dict]:
    traj = smooth_trajectory(2.0, PERIODS_S[controller], ROBOTS[controller])
    csv = write_csv(traj, tmp_path / "t.csv")
    mock_rec, run_rec = tmp_path / "mock.mcap", tmp_path / "run.mcap"
    with running_mock("--controller", controller, "--record", str(mock_rec)) as mock:
        r = run_urtraj("stream", str(csv), "--host", mock.host, "--via", way, "--controller",
                       controller, "--record", str(run_rec),
                       timeout_s=6 * TIMEOUT_UNIT_S)  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert f"{traj.n_samples} of {traj.n_samples} samples" in r.stdout
    ours = compare(traj.q_rad, load_run(run_rec)["commands"], ROBOTS[controller],
                   PERIODS_S[controller])  # fmt: skip
    theirs_run = load_run(mock_rec)
    theirs = compare(traj.q_rad, theirs_run["commands"], ROBOTS[controller],
                     PERIODS_S[controller], actual=theirs_run["actual"])  # fmt: skip
    rec = read_messages(run_rec)
    assert rec.complete
    assert {"/planned/joint_positions", "/planned/tcp_pose", "/robot/joint_states",
            "/robot/tcp_pose", "/events"} <= rec.topics  # fmt: skip
    meta = rec.metadata["urtraj.recording"]
    assert meta["way"] == way and meta["controller"] == controller and "version.ur-rtde" in meta
    if way == "servoj":  # the summary names the holds the mock counted, as compare counts them
        held = compare(traj.q_rad, theirs_run["commands"], ROBOTS[controller],
                       PERIODS_S[controller], holds_ns=theirs_run["holds"],
                       overwritten=theirs_run["overwritten"])  # fmt: skip
        assert f"holds: {held['holds']} (counted by the controller; " in r.stdout, r.stdout
        run_meta = rec.metadata["urtraj.run"]
        assert int(run_meta["servoj.controller_holds"]) == held["holds"]
        assert int(run_meta["servoj.samples"]) == traj.n_samples
        assert held["overwritten"] is not None
    return ours, theirs


@pytest.mark.parametrize("controller", ["cb3", "e-series"])
def test_servoj_commands_every_sample_bit_identical(tmp_path: Path, controller: str) -> None:
    ours, theirs = stream_and_compare(tmp_path, "servoj", controller)
    for result in (ours, theirs):  # what the client sent, and what the controller received
        assert result["missing"] == 0 and result["extra_setpoints"] == 0
        assert result["max_joint_error_rad"] == 0.0
    period = PERIODS_S[controller]
    assert abs(theirs["period_p50_s"] - period) < 0.25 * period
    assert theirs["tracking_max_error_rad"] < 0.05


def test_servoj_rt_priority_reaches_the_worker(tmp_path: Path) -> None:
    traj = smooth_trajectory(2.0, PERIODS_S["cb3"], ROBOTS["cb3"])
    csv = write_csv(traj, tmp_path / "t.csv")
    run_rec = tmp_path / "run.mcap"
    with running_mock("--controller", "cb3") as mock:
        r = run_urtraj("stream", str(csv), "--host", mock.host, "--via", "servoj",
                       "--rt-priority", "3", "--record", str(run_rec),
                       timeout_s=6 * TIMEOUT_UNIT_S)  # fmt: skip
    # what is tested is the scheduling both processes got, logged before the stream starts; a
    # VM that stalls the PC past ur_rtde's watchdog ends the run as it must (exit 4, named)
    stalled = r.returncode == 4 and "(the PC stalled)" in r.stderr
    assert r.returncode == 0 or stalled, r.stderr
    texts = [m.message["message"] for m in read_messages(run_rec).on_topic("/events")]
    mine = [t for t in texts if "SCHED_FIFO 3" in t and not t.startswith("servoJ worker")]
    worker = [t for t in texts if t.startswith("servoJ worker scheduling")]
    assert len(mine) == 1 and len(worker) == 1, texts
    if "refused" in mine[0]:  # without the privilege: both run at normal priority
        assert "SCHED_OTHER" in worker[0]
    else:
        assert worker[0] == "servoJ worker scheduling: SCHED_FIFO 3"


def test_program_upload_runs_every_sample(tmp_path: Path) -> None:
    _, theirs = stream_and_compare(tmp_path, "program", "cb3")
    assert theirs["missing"] == 0 and theirs["extra_setpoints"] == 0
    assert theirs["max_joint_error_rad"] == 0.0


def test_register_stream_sends_every_sample(tmp_path: Path) -> None:
    ours, theirs = stream_and_compare(tmp_path, "registers", "cb3")
    # what the client sent and what the program executed: every sample, once, in order, exact
    # (the look-ahead buffer absorbs a late packet; nothing is extrapolated or invented)
    for result in (ours, theirs):
        assert result["missing"] == 0 and result["extra_setpoints"] == 0
        assert result["max_joint_error_rad"] == 0.0


def test_a_limit_violation_is_refused_before_any_motion(tmp_path: Path) -> None:
    traj = with_step(smooth_trajectory(2.0, 0.008), 100, 0.2)
    csv = write_csv(traj, tmp_path / "t.csv")
    mock_rec = tmp_path / "mock.mcap"
    with running_mock("--record", str(mock_rec)) as mock:
        for way in ("servoj", "registers", "program"):
            r = run_urtraj("stream", str(csv), "--host", mock.host, "--via", way,
                           timeout_s=4 * TIMEOUT_UNIT_S)  # fmt: skip
            assert r.returncode == 3, r.stderr
            assert "joint 1 velocity (finite difference)" in r.stderr
            assert "sample 100" in r.stderr and "--force" in r.stderr
            assert "Traceback" not in r.stderr
    assert read_commands(mock_rec) == []


def test_sidecar_limits_are_the_ones_checked(tmp_path: Path) -> None:
    traj = smooth_trajectory(2.0, 0.008)
    csv = write_csv(traj, tmp_path / "t.csv")
    limits = {"joint_velocity_rad_s": [0.1] * 6, "joint_acceleration_rad_s2": [10.0] * 6,
              "cartesian_position_m": [1, 1, 1], "cartesian_velocity_m_s_rad_s": [1] * 6,
              "cartesian_acceleration_m_s2_rad_s2": [1] * 6}  # fmt: skip
    sidecar = {"robot": "ur5", "rate_hz": 125, "total_time_s": 2.0, "limits": limits}
    (tmp_path / "t.meta.json").write_text(json.dumps(sidecar))
    r = run_urtraj("stream", str(csv), "--host", "127.0.0.1", timeout_s=4 * TIMEOUT_UNIT_S)
    assert r.returncode == 3 and "sidecar limit 0.1 rad/s" in r.stderr


def test_starts_far_from_home_with_an_approach(tmp_path: Path) -> None:
    start = HOME_Q_RAD + np.array([0.3, 0.2, -0.2, 0.1, 0.2, -0.3])
    traj = smooth_trajectory(1.0, 0.008, q0=start)
    csv = write_csv(traj, tmp_path / "t.csv")
    with running_mock() as mock:
        for way in ("servoj", "registers"):
            r = run_urtraj("stream", str(csv), "--host", mock.host, "--via", way,
                           "--record", str(tmp_path / f"{way}.mcap"),
                           timeout_s=6 * TIMEOUT_UNIT_S)  # fmt: skip
            assert r.returncode == 0, r.stderr
    events = [
        m.message["name"] for m in read_messages(tmp_path / "servoj.mcap").on_topic("/events")
    ]
    assert "approach" in events and events.index("approach") < events.index("stream_start")
