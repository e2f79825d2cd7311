"""Faults during a run, against the mock: protective stop, dropped connection, Ctrl-C, and a
controller that is not ready. Each must end with the robot commanded to stop, one clear line
naming how far the run got, and an intact (finalized) recording."""

from __future__ import annotations

import os
import re
import signal
import subprocess
from pathlib import Path

import pytest

from drivers.wire.mcap_reader import read_commands, read_messages

from .mockproc import REPO_ROOT, TIMEOUT_UNIT_S, running_mock
from .test_drivers_helpers import (
    run_urtraj,
    smooth_trajectory,
    urtraj,
    wait_for,
    with_step,
    write_csv,
)

PROGRESS = re.compile(r"stopped at sample (\d+) of (\d+) \(t = (\d+\.\d{3}) s of (\d+\.\d{3}) s\)")
STREAM_COMMAND = {"servoj": "servoJ", "registers": "servoj"}


def events(path: Path) -> list[tuple[str, str]]:
    rec = read_messages(path, ["/events"])
    return [(m.message["name"], m.message["message"]) for m in rec.messages]


def progress(stderr: str) -> tuple[int, int]:
    match = PROGRESS.search(stderr)
    assert match, stderr
    k, n = int(match.group(1)), int(match.group(2))
    assert 0 < k < n and float(match.group(3)) == pytest.approx((k - 1) * 0.008, abs=1e-3)
    return k, n


def assert_intact_run_recording(path: Path, reason: str) -> None:
    rec = read_messages(path)
    assert rec.complete, "the run's recording was not finalized"
    aborts = [text for name, text in events(path) if name == "abort"]
    assert aborts and aborts[0].startswith(reason)
    assert rec.on_topic("/planned/joint_positions") and rec.on_topic("/robot/joint_states")


def start_stream(csv: Path, host: str, way: str, record: Path) -> subprocess.Popen[str]:
    return subprocess.Popen(urtraj("stream", str(csv), "--host", host, "--via", way,
                                   "--record", str(record)),
                            cwd=REPO_ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)  # fmt: skip


def wait_streaming(mock_rec: Path, command: str, count: int,
                   proc: subprocess.Popen[str]) -> None:  # fmt: skip
    def enough() -> bool:
        if proc.poll() is not None:
            raise AssertionError(f"the stream ended early: {proc.communicate()}")
        try:
            return sum(c.command == command for c in read_commands(mock_rec)) >= count
        except Exception:  # the file may not exist yet
            return False

    wait_for(enough, 4 * TIMEOUT_UNIT_S, f"{count} {command} commands")


def test_protective_stop_raised_by_the_controller(tmp_path: Path) -> None:
    csv = write_csv(with_step(smooth_trajectory(3.0, 0.008), 150, 0.2), tmp_path / "step.csv")
    mock_rec, run_rec = tmp_path / "mock.mcap", tmp_path / "run.mcap"
    with running_mock("--record", str(mock_rec)) as mock:
        r = run_urtraj("stream", str(csv), "--host", mock.host, "--force", "--record",
                       str(run_rec), timeout_s=4 * TIMEOUT_UNIT_S)  # fmt: skip
        assert r.returncode == 4, r.stderr
        assert "the controller raised a protective stop" in r.stderr
        k, n = progress(r.stderr)
        assert 150 < k <= 160 and n == 376
        assert "dashboard stop sent" in r.stderr  # servoStop is refused while stopped
        # a controller that is protective-stopped is reported before any motion
        before = len(read_commands(mock_rec))
        smooth = write_csv(smooth_trajectory(1.0, 0.008), tmp_path / "smooth.csv")
        again = run_urtraj("stream", str(smooth), "--host", mock.host,
                           timeout_s=4 * TIMEOUT_UNIT_S)  # fmt: skip
        assert again.returncode == 4 and "protective-stopped" in again.stderr, again.stderr
        assert "Traceback" not in again.stderr
    assert len(read_commands(mock_rec)) == before  # nothing was commanded the second time
    assert_intact_run_recording(run_rec, "protective_stop")
    kinds = [name for name, _ in events(mock_rec)]
    assert "protective_stop" in kinds


@pytest.mark.parametrize("way", ["servoj", "registers"])
def test_dropped_connection_mid_stream(tmp_path: Path, way: str) -> None:
    csv = write_csv(smooth_trajectory(4.0, 0.008), tmp_path / "t.csv")
    mock_rec, run_rec = tmp_path / "mock.mcap", tmp_path / "run.mcap"
    with running_mock("--record", str(mock_rec)) as mock:
        proc = start_stream(csv, mock.host, way, run_rec)
        wait_streaming(mock_rec, STREAM_COMMAND[way], 100, proc)
        os.kill(mock.process.pid, signal.SIGUSR1)  # controller restart: sockets cut, 1 s down
        _, err = proc.communicate(timeout=4 * TIMEOUT_UNIT_S)
        assert proc.returncode == 4, err
        assert "lost" in err or "closed" in err
        progress(err)
        assert "stopj(2) sent" in err  # retried until the controller answered again
    assert_intact_run_recording(run_rec, "dropped")
    texts = " ".join(text for _, text in events(mock_rec))
    assert "urtraj_line" in texts or "dashboard stop" in texts


@pytest.mark.parametrize("way", ["servoj", "registers"])
def test_sigint_during_a_stream(tmp_path: Path, way: str) -> None:
    csv = write_csv(smooth_trajectory(4.0, 0.008), tmp_path / "t.csv")
    mock_rec, run_rec = tmp_path / "mock.mcap", tmp_path / "run.mcap"
    with running_mock("--record", str(mock_rec)) as mock:
        proc = start_stream(csv, mock.host, way, run_rec)
        wait_streaming(mock_rec, STREAM_COMMAND[way], 100, proc)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=4 * TIMEOUT_UNIT_S)
        assert proc.returncode == 130, err
        assert "interrupted (Ctrl-C)" in err and "Traceback" not in err
        k, _ = progress(err)
    assert_intact_run_recording(run_rec, "interrupted")
    sent = [m for m in read_messages(run_rec).on_topic("/commanded/joint_positions")]
    assert len(sent) == k
    mock_events = events(mock_rec)
    if way == "servoj":
        assert ("command", "servoStop") in mock_events
    else:
        assert any("stopped, state 6" in text for _, text in mock_events)  # ABORTED -> stopj
        assert "the program stopped the arm" in err


def test_a_worker_crashed_by_a_cut_connection_is_reported_as_lost() -> None:
    """ur_rtde may die by SIGSEGV when the controller cuts its sockets (seen in CI): the
    supervisor names the signal and, when its stop found the controller unreachable, says
    that the connection was lost; a crash with the controller still there says only that."""
    from drivers.stream.program_upload import UNREACHABLE
    from drivers.stream.servoj_stream import _exit_detail

    cut = _exit_detail(-11, "RTDE receive", f"{UNREACHABLE} for 0.9 s, then stopj(2) sent")
    assert "killed by SIGSEGV inside ur_rtde" in cut and "connection" in cut and "lost" in cut
    crash = _exit_detail(-11, "", "stopj(2) sent, dashboard stop sent")
    assert "SIGSEGV" in crash and "lost" not in crash
    assert _exit_detail(3, "boom", "stopj(2) sent") == "the servoJ worker exited (3): boom"


def test_a_crashed_worker_s_abort_event_names_the_reason_first(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The run recording's abort event starts with the reason ("dropped: ..."), as the
    worker's own abort events do, also when the worker died without a report."""
    from types import SimpleNamespace

    import numpy as np

    from drivers.record.run_recording import RunLog
    from drivers.stream import servoj_stream
    from drivers.stream.program_upload import UNREACHABLE
    from drivers.stream.settings import StreamSettings

    stop = f"{UNREACHABLE} for 1.0 s, then stopj(2) sent, dashboard stop sent"
    monkeypatch.setattr(servoj_stream, "stop_robot", lambda host: stop)
    traj = SimpleNamespace(q_rad=np.zeros((10, 6)), n_samples=10, sample_period_s=0.008)
    log = RunLog(way="servoj", command_name="servoJ")
    log.sent.append((1, 0, [0.0] * 6, {}))
    sup = servoj_stream._Supervisor("127.0.0.9", SimpleNamespace(trajectory=traj), log,
                                    StreamSettings())  # type: ignore[arg-type]  # fmt: skip
    with pytest.raises(servoj_stream.StreamAborted) as raised:
        sup.result(-11, "RTDEControlInterface: Robot is disconnected, reconnecting...")
    assert raised.value.reason == "dropped"
    aborts = [text for _, kind, text, _ in log.events if kind == "abort"]
    assert len(aborts) == 1 and aborts[0].startswith("dropped: the servoJ worker was killed by")
    assert "SIGSEGV" in aborts[0] and "lost" in aborts[0] and aborts[0].endswith(stop)
