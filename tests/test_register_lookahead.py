"""The register way's look-ahead protocol against the mock (issue 12): a busy machine costs no
setpoint, and a client that stops feeding the buffer gets a stop ramp, never an invented
setpoint.

Each test runs ``urtraj stream --via registers`` in a subprocess beside a mock process.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from drivers.analysis.compare import compare, load_run
from drivers.wire.mcap_reader import read_commands, read_messages

from .mockproc import REPO_ROOT, TIMEOUT_UNIT_S, running_mock
from .test_drivers_faults import assert_intact_run_recording, events, wait_streaming
from .test_drivers_helpers import UR5, run_urtraj, smooth_trajectory, urtraj, write_csv

PERIOD_S = 0.008
"""CB3 control period, s (the tests stream CB3 trajectories)."""


def busy_loop() -> subprocess.Popen[bytes]:
    """A CPU-bound process (killed by the caller)."""
    return subprocess.Popen([sys.executable, "-c", "while True: pass"])


def test_a_register_stream_beside_a_busy_loop_executes_every_sample_once(tmp_path: Path) -> None:
    traj = smooth_trajectory(2.0, PERIOD_S)
    csv = write_csv(traj, tmp_path / "t.csv")
    mock_rec, run_rec = tmp_path / "mock.mcap", tmp_path / "run.mcap"
    load = busy_loop()
    try:
        with running_mock("--record", str(mock_rec)) as mock:
            r = run_urtraj("stream", str(csv), "--host", mock.host, "--via", "registers",
                           "--record", str(run_rec), timeout_s=6 * TIMEOUT_UNIT_S)  # fmt: skip
    finally:
        load.kill()
        load.wait()
    assert r.returncode == 0, r.stderr
    assert f"{traj.n_samples} of {traj.n_samples} samples" in r.stdout
    assert "buffer minimum" in r.stdout and "late packets" in r.stdout
    for path in (mock_rec, run_rec):
        run = load_run(path)
        result = compare(traj.q_rad, run["commands"], UR5, PERIOD_S)
        assert result["missing"] == 0 and result["extra_setpoints"] == 0, (path.name, result)
        assert result["max_joint_error_rad"] == 0.0
    # the mock executed the plan's samples in order, bit for bit
    servoed = np.array([c.q_rad for c in read_commands(mock_rec) if c.command == "servoj"])
    assert np.array_equal(servoed, traj.q_rad)
    meta = read_messages(run_rec).metadata["urtraj.run"]
    assert int(meta["delivery.lookahead_samples"]) == 100  # 0.8 s at 125 Hz
    assert 0 < int(meta["delivery.buffer_min_samples"]) <= 100
    assert float(meta["delivery.lead_p99_s"]) <= 100 * PERIOD_S + 1e-9


def test_a_paused_client_underflows_into_a_stop_ramp(tmp_path: Path) -> None:
    traj = smooth_trajectory(4.0, PERIOD_S)
    csv = write_csv(traj, tmp_path / "t.csv")
    mock_rec, run_rec = tmp_path / "mock.mcap", tmp_path / "run.mcap"
    lookahead = 25  # 0.2 s: the 1 s pause empties it
    with running_mock("--record", str(mock_rec)) as mock:
        proc = subprocess.Popen(urtraj("stream", str(csv), "--host", mock.host, "--via",
                                       "registers", "--lookahead-samples", str(lookahead),
                                       "--record", str(run_rec)),
                                cwd=REPO_ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                text=True)  # fmt: skip
        try:
            wait_streaming(mock_rec, "servoj", 150, proc)
            proc.send_signal(signal.SIGSTOP)
            time.sleep(1.0)
            proc.send_signal(signal.SIGCONT)
            _, err = proc.communicate(timeout=6 * TIMEOUT_UNIT_S)
        finally:
            proc.kill()
            proc.wait()
    assert proc.returncode == 4, err
    assert "Traceback" not in err
    assert "buffer ran empty at sample" in err and "no setpoint was invented" in err
    k = int(err.split("buffer ran empty at sample ")[1].split(" ")[0])
    assert 150 <= k < traj.n_samples - 100
    assert f"stopped at sample {k} of {traj.n_samples}" in err
    assert_intact_run_recording(run_rec, "underflow")
    mock_events = events(mock_rec)
    assert not any(name == "protective_stop" for name, _ in mock_events), mock_events
    assert any(f"buffer underflow at sample {k}" in text for _, text in mock_events)
    assert any("stopped, state 4" in text for _, text in mock_events)
    # samples 0 .. k-1 exactly, then the ramp: along the last step, slowing to rest
    servoed = np.array([c.q_rad for c in read_commands(mock_rec) if c.command == "servoj"])
    assert np.array_equal(servoed[:k], traj.q_rad[:k])
    ramp = servoed[k - 1 :]
    steps = np.diff(ramp, axis=0)
    last = traj.q_rad[k - 1] - traj.q_rad[k - 2]
    assert len(steps) >= 2
    scale = steps @ last / (last @ last)  # each ramp step as a multiple of the last plan step
    assert np.allclose(steps, np.outer(scale, last), atol=1e-12)  # along the plan's direction
    assert np.all(np.diff(scale) < 0) and scale[0] < 1 and scale[-1] == 0  # down to rest
    speed = np.abs(last).max() / PERIOD_S
    decel = (np.abs(np.diff(np.concatenate([[1.0], scale]))) * speed / PERIOD_S).max()
    assert decel <= 4.0 + 1e-6  # the program's ramp deceleration, rad/s^2
    # compare: every recorded command classified by its source; the ramp is no extra
    run = load_run(mock_rec)
    result = compare(traj.q_rad, run["commands"], UR5, PERIOD_S, holds_ns=run["holds"])
    n_ramp = len(servoed) - k
    counts = dict(result["source_counts"])
    # (a hold is a tick the mock's interpreter thread missed on a loaded machine: the arm
    # re-executes its target; it neither adds nor loses a setpoint)
    assert counts.pop("hold") == result["holds"]
    assert counts == {"plan": k, "extrapolation": 0, "stop_ramp": n_ramp, "extra": 0}
    assert result["extra_setpoints"] == 0 and result["missing"] == traj.n_samples - k
    assert result["max_joint_error_rad"] == 0.0
    assert result["stop_ramps"] == [{"after_sample": k - 1, "setpoints": n_ramp,
                                     "t_s": result["source_runs"][-1]["t_s"]}]  # fmt: skip
    runs = [r for r in result["source_runs"] if r["source"] != "hold"]
    assert [r["source"] for r in runs] == ["plan"] * (len(runs) - 1) + ["stop_ramp"]
    assert runs[0]["first_sample"] == 0 and runs[-2]["last_sample"] == k - 1
    assert f"stop ramp ({n_ramp} setpoints) after sample {k - 1}" in result["sources_text"]
    ramp_sources = {c.extra.get("setpoint_source") for c in read_commands(mock_rec)
                    if c.command == "servoj"}  # fmt: skip
    assert ramp_sources == {"plan", "stop_ramp"}


def test_lookahead_program_parameters_are_checked() -> None:
    import pytest

    from drivers.stream.settings import StreamSettings
    from urscript.errors import ExportParameterError
    from urscript.lookahead_program import LookaheadRegisters, render_lookahead_program

    regs = LookaheadRegisters()
    assert regs.setpoints_per_package == 4
    assert regs.input_fields[0] == "input_double_register_24"
    assert regs.input_fields[23] == "input_double_register_47"
    assert regs.input_fields[24:] == tuple(f"input_int_register_{i}" for i in (24, 25, 26, 27))
    assert LookaheadRegisters(36).setpoints_per_package == 2  # doubles 36-47
    text = render_lookahead_program(controller="e-series", capacity=250)
    assert "servoj(q_target, t=0.002" in text and "250 setpoints (0.5 s)" in text
    for bad in (1, 1001):
        with pytest.raises(ExportParameterError, match="capacity"):
            render_lookahead_program(controller="cb3", capacity=bad)
    with pytest.raises(ValueError, match="lookahead_samples = 1 is outside 2-1000 samples"):
        StreamSettings(lookahead_samples=1)
    assert StreamSettings().lookahead_for(0.008) == 100
    assert StreamSettings().lookahead_for(0.002) == 400
    assert StreamSettings(lookahead_samples=30).lookahead_for(0.002) == 30


def test_a_bad_lookahead_flag_is_one_line_exit_2(tmp_path: Path) -> None:
    csv = write_csv(smooth_trajectory(1.0, PERIOD_S), tmp_path / "t.csv")
    r = run_urtraj("stream", str(csv), "--host", "127.0.0.1", "--via", "registers",
                   "--lookahead-samples", "0", timeout_s=4 * TIMEOUT_UNIT_S)  # fmt: skip
    assert r.returncode == 2, r.stderr
    assert "lookahead_samples = 0 is outside 2-1000 samples" in r.stderr
    assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1
