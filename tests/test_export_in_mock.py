"""The exported paper program (and the smooth paper-smooth plan), sent to the running mock's
port 30002, makes the mock command exactly the planned joint samples, one servoj per tick."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest

from drivers.wire.mcap_reader import read_messages
from drivers.wire.mcap_writer import read_commands
from planner.trajectory import Trajectory
from tests.mockproc import play_to_end, running_mock
from urtraj.cli import main

CASES = [("paper", "cb3", "125", "compact"), ("paper", "cb3", "125", "literal"),
         ("paper-ur5e", "e-series", "500", "compact"), ("paper-ur5e", "e-series", "500", "literal"),
         ("paper-smooth", "cb3", "125", "compact")]  # fmt: skip
PLAN_FLAGS = {"paper": [], "paper-ur5e": [], "paper-smooth": ["--optimizer", "smooth"]}
PAPER_TOML = Path(__file__).parent.parent / "planner" / "scenarios" / "paper.toml"


def _scenario(name: str, root: Path) -> str:
    """A bundled scenario's name, or ``paper-ur5e``: the paper's key poses on a UR5e (an
    e-Series controller runs a UR5e trajectory, not the paper's UR5 one)."""
    if name != "paper-ur5e":
        return name
    path = root / "paper-ur5e.toml"
    text = PAPER_TOML.read_text().replace('model = "ur5"', 'model = "ur5e"')
    path.write_text(text.replace('name = "paper"', 'name = "paper-ur5e"'))
    return str(path)


def _run_in_mock(program: Path, controller: str, record: Path) -> None:
    with running_mock("--controller", controller, "--record", str(record)) as mock:
        play_to_end(mock, program.read_text())


@pytest.fixture(scope="module")
def runs(
    tmp_path_factory: pytest.TempPathFactory,
) -> dict[tuple[str, str], tuple[Trajectory, Path]]:
    root = tmp_path_factory.mktemp("export_mock")
    jobs = {}
    for scenario, controller, rate, form in CASES:
        traj = root / f"{scenario}_{rate}.csv"
        if not traj.exists():
            args = ["plan", _scenario(scenario, root), "--rate-hz", rate, "--out", str(traj),
                    "--quiet"]  # fmt: skip
            assert main(args + PLAN_FLAGS[scenario]) == 0
        prog = root / f"{scenario}_{controller}_{form}.script"
        assert main(["export", "urscript", str(traj), "--controller", controller, "--form", form,
                     "--out", str(prog)]) == 0  # fmt: skip
        jobs[(scenario, controller, form)] = (traj, prog, root / f"{prog.stem}.mcap")
    with ThreadPoolExecutor(len(jobs)) as pool:
        futures = [pool.submit(_run_in_mock, p, c, r) for (_, c, _), (_, p, r) in jobs.items()]
        for f in futures:
            f.result()
    return {k: (Trajectory.from_csv_text(t.read_text()), r) for k, (t, _, r) in jobs.items()}


@pytest.mark.parametrize("scenario,controller,rate,form", CASES)
def test_mock_commands_exactly_the_planned_samples(
    runs: dict[tuple[str, str, str], tuple[Trajectory, Path]],
    scenario: str, controller: str, rate: str, form: str,
) -> None:  # fmt: skip
    traj, record = runs[(scenario, controller, form)]
    commands = read_commands(record)
    assert commands[0].command == "movej"
    servo = [c for c in commands if c.command == "servoj"]
    assert len(servo) == traj.n_samples
    q = np.array([c.q_rad for c in servo])
    assert np.max(np.abs(q - traj.q_rad)) <= 1e-9
    period = 1.0 / float(rate)
    assert all(c.extra["t"] == pytest.approx(period, abs=1e-12) for c in servo)
    # one servoj per control tick: the mock runs the program in controller time and stamps its
    # commands with their ticks, whole periods apart; a longer gap is a tick the program lost
    # (a cycle that ran late) or one the mock skipped (a stall past its catch-up bound)
    period_ns = round(period * 1e9)
    gaps = np.diff(np.array([c.arrival_ns for c in servo], dtype=np.int64))
    assert np.all(gaps > 0) and np.all(gaps % period_ns == 0)
    assert np.median(gaps) == period_ns
    lost_ticks = int(np.sum(gaps // period_ns - 1))
    assert lost_ticks <= _skipped_ticks(record) + 0.05 * len(servo)


def _skipped_ticks(record: Path) -> int:
    """Control ticks the mock skipped (its ``tick_overrun`` events: "skipped N control ticks")."""
    texts = [m.message["message"] for m in read_messages(record).on_topic("/events")
             if m.message["name"] == "tick_overrun"]  # fmt: skip
    return sum(int(text.split()[1]) for text in texts)
