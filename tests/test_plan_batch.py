"""``urtraj plan A B ... --out-dir DIR``: a batch of plans in this process, a process pool or
on a Dask cluster (a ``distributed.LocalCluster`` on 127.0.0.1 here)."""

from __future__ import annotations

import csv
import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from planner.scenario import bundled_scenarios
from tests.mockproc import TIMEOUT_UNIT_S
from urtraj import batch, batch_pool
from urtraj.batch import TABLE_COLUMNS, TABLE_NAME, batch_names
from urtraj.cli import main

ROOT = Path(__file__).resolve().parents[1]
BUNDLED = ("paper", "paper-tool", "paper-smooth")
PLAN_FILES = (".csv", ".meta.json", ".summary.json")


def _table(folder: Path) -> list[dict[str, str]]:
    with (folder / TABLE_NAME).open(encoding="utf-8", newline="") as fh:
        reader = csv.DictReader(fh)
        assert tuple(reader.fieldnames or ()) == TABLE_COLUMNS
        return list(reader)


def _summary(path: Path) -> dict[str, object]:
    data = json.loads(path.read_text(encoding="utf-8"))
    assert isinstance(data["wall_time_s"], float)
    del data["wall_time_s"]  # the one field that is a measurement, not the plan
    return dict(data)


@pytest.fixture(scope="module")
def alone(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Each bundled scenario planned by itself, as ``urtraj plan NAME --out --summary``."""
    out = tmp_path_factory.mktemp("alone")
    for name in BUNDLED:
        code = main(["plan", name, "--out", str(out / f"{name}.csv"),
                     "--summary", str(out / f"{name}.summary.json"), "--quiet"])  # fmt: skip
        assert code == 0
    return out


def _assert_same_plans(batch: Path, alone: Path, names: tuple[str, ...]) -> None:
    rows = {r["name"]: r for r in _table(batch)}
    assert list(rows) == list(names)
    for name in names:
        for suffix in (".csv", ".meta.json"):  # byte for byte
            assert (batch / f"{name}{suffix}").read_bytes() == (
                alone / f"{name}{suffix}"
            ).read_bytes(), f"{name}{suffix}"
        summary = _summary(batch / f"{name}.summary.json")
        assert summary == _summary(alone / f"{name}.summary.json")
        assert rows[name]["exit_code"] == "0" and rows[name]["status"] == "ok"
        assert float(rows[name]["total_time_s"]) == summary["total_time_s"]  # exactly
        binding = summary["binding"]
        assert isinstance(binding, dict)
        assert rows[name]["binding"] == f"{binding['constraint']} axis {binding['axis'] + 1}"
        assert int(rows[name]["evaluations"]) == summary["evaluations"]


@pytest.mark.parametrize("start", ["default", "spawn"])
def test_batch_in_a_pool_plans_what_each_plan_alone_does(
    start: str, alone: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:  # fmt: skip
    """Planned by pool workers (forkserver here, or spawn as on macOS and Windows): the same
    bytes as each plan alone."""
    if start == "spawn":
        monkeypatch.setattr(batch_pool, "_start_method", lambda: "spawn")
    assert set(BUNDLED) <= set(bundled_scenarios())
    code = main(["plan", *BUNDLED, "--out-dir", str(tmp_path), "--jobs", "2"])
    assert code == 0
    _assert_same_plans(tmp_path, alone, BUNDLED)
    printed = capsys.readouterr().out.splitlines()
    assert printed[0].split()[:3] == ["scenario", "T", "s"]
    for name, line in zip(BUNDLED, printed[1:4], strict=True):
        t = json.loads((tmp_path / f"{name}.summary.json").read_text())["total_time_s"]
        assert line.split()[:2] == [name, f"{t:.3f}"] and " 0 ok" in line
    assert not list(tmp_path.glob(".*.tmp"))


def test_batch_in_this_process_plans_the_same(alone: Path, tmp_path: Path) -> None:
    assert main(["plan", "paper", "paper-tool", "--out-dir", str(tmp_path), "--quiet"]) == 0
    _assert_same_plans(tmp_path, alone, ("paper", "paper-tool"))


def _paper_text() -> str:
    from importlib import resources

    return (resources.files("planner") / "scenarios" / "paper.toml").read_text(encoding="utf-8")


def test_a_failing_scenario_does_not_stop_the_others(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    (tmp_path / "a" / "cell.toml").write_text("name = 'broken'\n[[poses", encoding="utf-8")
    (tmp_path / "b" / "cell.toml").write_text(_paper_text(), encoding="utf-8")
    out = tmp_path / "out"
    out.mkdir()
    stale = {f"cell-2{s}": "old\n" for s in PLAN_FILES} | {TABLE_NAME: "old\n"}
    for name, text in stale.items():  # an earlier run's files
        (out / name).write_text(text, encoding="utf-8")
    args = ["plan", "paper", str(tmp_path / "a" / "cell.toml"), str(tmp_path / "b" / "cell.toml"),
            "--out-dir", str(out), "--jobs", "2", "--quiet"]  # fmt: skip
    assert main(args) == 2  # the highest code: one scenario is bad input
    rows = _table(out)
    assert [r["name"] for r in rows] == ["paper", "cell-2", "cell-3"]
    assert [r["exit_code"] for r in rows] == ["0", "2", "0"]
    assert rows[1]["status"] == "bad input" and "TOML" in rows[1]["message"]
    assert rows[1]["total_time_s"] == "" and rows[1]["evaluations"] == ""
    assert rows[2]["total_time_s"] == rows[0]["total_time_s"]  # the paper under another name
    # the failed scenario's files of an earlier run are gone; the others are complete
    assert not any((out / f"cell-2{s}").exists() for s in PLAN_FILES)
    for name in ("paper", "cell-3"):
        assert all((out / f"{name}{s}").is_file() for s in PLAN_FILES)
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith("urtraj: cell-2: ") and "TOML" in err[0]


def test_an_infeasible_scenario_is_refused_and_its_summary_kept(tmp_path: Path) -> None:
    broken = tmp_path / "broken.toml"
    broken.write_text("name = 1\n", encoding="utf-8")
    code = main(["plan", "paper", str(broken), "--out-dir", str(tmp_path / "out"), "--quiet",
                 "--intervals", "0.5,0.5,0.5,0.5,0.5"])  # fmt: skip
    assert code == 3  # refused (3) is higher than bad input (2)
    rows = _table(tmp_path / "out")
    assert [(r["exit_code"], r["status"]) for r in rows] == [
        ("3", "infeasible"),
        ("2", "bad input"),
    ]
    summary = json.loads((tmp_path / "out" / "paper.summary.json").read_text(encoding="utf-8"))
    assert summary["feasible"] is False and summary["evaluated_intervals_s"] == [0.5] * 5
    assert "infeasible:" in rows[0]["message"]
    assert float(rows[0]["total_time_s"]) == summary["total_time_s"]
    assert not (tmp_path / "out" / "paper.csv").exists()


def test_batch_names_are_unique_and_stable() -> None:
    assert batch_names(["paper", "x/a.toml", "y/b.toml"]) == ["paper", "a", "b"]
    assert batch_names(["x/a.toml", "y/a.toml", "z/A.toml", "b.toml"]) == ["a-1", "a-2", "A-3", "b"]
    assert batch_names(["batch.toml", "paper"]) == ["batch-1", "paper"]  # the table's name
    # a name made unique by its position that meets a real stem is made unique again
    names = batch_names(["p/a.toml", "q/a.toml", "a-1.toml"])
    assert len({n.casefold() for n in names}) == 3 and names[2].startswith("a-1")


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["paper", "nosuch.toml", "--out-dir", "{out}"], "scenario 2 'nosuch.toml': no such file"),
        (["paper", "{tmp}", "--out-dir", "{out}"], "is a folder"),
        (
            ["paper", "--out-dir", "{out}", "--jobs", "0"],
            "--jobs must be at least 1 process, got 0",
        ),
        (["paper", "--out-dir", "{file}"], "is a file, not a folder"),
        (["paper", "--out-dir", "{file}/sub"], "cannot create it"),
        (["paper", "paper-tool"], "2 scenarios given: a batch needs --out-dir DIR"),
        (["paper", "--jobs", "2"], "--jobs and --dask plan a batch"),
        (["paper", "--out-dir", "{out}", "--out", "x.csv"], "--out, --summary and --figures"),
        (["paper", "--out-dir", "{out}", "--dask", "127.0.0.1:1", "--jobs", "2"], "exclude"),
        (["paper", "--out-dir", "{out}", "--dask", "nonsense::"], "no scheduler address"),
        (["paper", "--out-dir", "{out}", "--dask", "x:1", "--dask-timeout-s", "0"], "> 0 s"),
    ],
)
def test_bad_batch_input_is_one_line_and_exit_2_before_any_plan(
    args: list[str], needle: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    file = tmp_path / "a-file"
    file.write_text("", encoding="utf-8")
    out = tmp_path / "out"
    fill = {"{out}": str(out), "{file}": str(file), "{tmp}": str(tmp_path)}
    argv = [a.replace("{file}", str(file)) if a.startswith("{file}") else fill.get(a, a)
            for a in args]  # fmt: skip
    assert main(["plan", *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("urtraj: error: ") and needle in err[0], err
    assert not out.exists() or not any(out.iterdir())  # nothing planned


def _env() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": str(ROOT)}


def test_batch_on_a_dask_cluster(alone: Path, tmp_path: Path) -> None:
    import distributed  # the test extra has it

    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                                  protocol="tcp://", host="127.0.0.1",
                                  dashboard_address=None) as cluster:  # fmt: skip
        address = cluster.scheduler_address
        listening = [address, *(w.address for w in cluster.workers.values())]
        assert all(a.startswith("tcp://127.0.0.1:") for a in listening), listening
        proc = subprocess.run(
            [sys.executable, "-m", "urtraj.cli", "plan", "paper", "paper-tool",
             "--out-dir", str(tmp_path), "--dask", address, "--quiet"],
            env=_env(), capture_output=True, text=True, timeout=12 * TIMEOUT_UNIT_S,
        )  # fmt: skip
        executed = sum(w.state.executed_count for w in cluster.workers.values())
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert executed == 2  # planned by the cluster's worker, not here
    _assert_same_plans(tmp_path, alone, ("paper", "paper-tool"))


def test_a_dask_scheduler_that_does_not_answer_is_exit_4(tmp_path: Path) -> None:
    with socket.socket() as s:  # a port nothing listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    address = f"tcp://127.0.0.1:{port}"
    t0 = time.monotonic()
    proc = subprocess.run(
        [sys.executable, "-m", "urtraj.cli", "plan", "paper", "--out-dir", str(tmp_path / "o"),
         "--dask", address, "--dask-timeout-s", "1"],
        env=_env(), capture_output=True, text=True, timeout=6 * TIMEOUT_UNIT_S,
    )  # fmt: skip
    assert proc.returncode == 4
    err = proc.stderr.strip().splitlines()
    assert len(err) == 1 and f"cannot reach the Dask scheduler at {address} within 1 s" in err[0]
    assert time.monotonic() - t0 < 4 * TIMEOUT_UNIT_S
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize(
    ("jobs", "to", "after_s"),
    [("2", "group", 0.5), ("2", "group", 2.5), ("2", "parent", 2.5), ("1", "parent", 1.5)],
)
def test_ctrl_c_cancels_the_batch(jobs: str, to: str, after_s: float, tmp_path: Path) -> None:
    """SIGINT to the process group (a terminal's Ctrl-C) or to the command alone, while the
    pool starts or while it plans: exit 130 at once, every plan written is complete, no table,
    no process left behind."""
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [sys.executable, "-m", "urtraj.cli", "plan", *["paper-smooth"] * 12,
         "--optimizer", "smooth", "--out-dir", str(out), "--jobs", jobs],
        env=_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        start_new_session=True,
    )  # fmt: skip
    try:
        # 12 smooth plans take many seconds: once the output folder is made (the inputs are
        # checked), interrupt the batch while it loads, starts the pool or plans
        deadline = time.monotonic() + 6 * TIMEOUT_UNIT_S
        while time.monotonic() < deadline and proc.poll() is None and not out.is_dir():
            time.sleep(0.02)
        time.sleep(after_s)
        assert proc.poll() is None, "the batch ended before the interrupt"
        if to == "group":
            os.killpg(proc.pid, signal.SIGINT)
        else:
            proc.send_signal(signal.SIGINT)
        t0 = time.monotonic()
        _, err = proc.communicate(timeout=6 * TIMEOUT_UNIT_S)
        stopped_s = time.monotonic() - t0
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 130, err[-3000:]
    assert stopped_s < 3 * TIMEOUT_UNIT_S
    lines = err.strip().splitlines()
    assert lines[-1].startswith("urtraj: error: interrupted after "), err[-3000:]
    assert "Traceback" not in err
    assert not (out / TABLE_NAME).exists()
    names = {p.name.split(".")[0] for p in out.iterdir()}
    for name in names:  # whatever was written is a whole plan
        assert sorted(p.name for p in out.glob(f"{name}.*")) == sorted(
            f"{name}{s}" for s in PLAN_FILES
        )
    deadline = time.monotonic() + TIMEOUT_UNIT_S  # the pool's workers are gone too
    while time.monotonic() < deadline and _group_alive(proc.pid):
        time.sleep(0.05)
    assert not _group_alive(proc.pid)


def _group_alive(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    return True


def test_a_batch_keeps_no_plan_text_once_written(tmp_path: Path) -> None:
    from planner.options import PlanOptions

    rows_seen: list[batch.BatchRow] = []
    jobs = batch.load_jobs(["paper", "paper"], PlanOptions())
    rows = batch.run_batch(jobs, tmp_path, on_row=rows_seen.append)
    assert rows == rows_seen  # in the scenarios' order, as they ended (one after the other)
    for row in rows:
        assert row.files == ()  # the text went to the files, not into the table
        assert sorted(row.written) == sorted(f"{row.name}{s}" for s in PLAN_FILES)
        assert all((tmp_path / name).is_file() for name in row.written)
