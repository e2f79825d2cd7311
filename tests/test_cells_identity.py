"""Export and stream refuse (exit 3, one line) a trajectory for another arm than the robot
they talk to reports: another model, or another calibrated table (issue 9). The robot's model
and DH table come from its primary interface; ``--force`` skips the check and says so."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from drivers.stream.primary_client import read_identity
from planner.calibration import ArmCalibration, format_calibration_toml

from .cell_helpers import two_pose_cell, urtraj_in
from .mockproc import TIMEOUT_UNIT_S, running_mock

pytest.importorskip("rtde_control")

_RNG = np.random.default_rng(21)
CALIBRATION = ArmCalibration(
    "ur5", *(tuple(_RNG.uniform(-s, s, 6)) for s in (3e-3, 3e-3, 2e-3, 2e-3))
)


@pytest.fixture(scope="module")
def cell(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A nominal and a calibrated plan of the same UR5 cell, and the calibration file."""
    folder = tmp_path_factory.mktemp("identity")
    (folder / "cell.toml").write_text(two_pose_cell())
    (folder / "cal.toml").write_text(format_calibration_toml(CALIBRATION))
    for out, extra in (("nominal.csv", ()), ("calibrated.csv", ("--calibration", "cal.toml"))):
        done = urtraj_in("plan", "cell.toml", "--out", out, "--quiet", *extra, cwd=folder)
        assert done.returncode == 0, done.stderr
    return folder


def test_the_mock_reports_its_model_and_table() -> None:
    with running_mock("--model", "ur10") as mock:
        identity = read_identity(mock.host, timeout_s=2 * TIMEOUT_UNIT_S)
    assert identity.robot == "ur10"
    assert identity.calibration_checksum == ArmCalibration("ur10").checksum  # nominal table


def test_stream_refuses_a_plan_for_another_model(cell: Path) -> None:
    with running_mock("--model", "ur10") as mock:
        refused = urtraj_in("stream", "nominal.csv", "--host", mock.host, "--quiet", cwd=cell)
        assert refused.returncode == 3
        assert refused.stderr.count("\n") == 1 and "Traceback" not in refused.stderr
        assert "nominal.csv was planned for a ur5, the robot at" in refused.stderr
        assert "reports a ur10" in refused.stderr and "--force" in refused.stderr
        forced = urtraj_in("stream", "nominal.csv", "--host", mock.host, "--quiet", "--force",
                         cwd=cell)  # fmt: skip
    assert forced.returncode == 0, forced.stderr
    assert "warning: --force: the robot's model and calibration were not compared" in forced.stderr


def test_stream_refuses_a_plan_for_another_calibration(cell: Path) -> None:
    with running_mock("--calibration", str(cell / "cal.toml")) as mock:
        refused = urtraj_in("stream", "nominal.csv", "--host", mock.host, "--quiet", cwd=cell)
        assert refused.returncode == 3 and refused.stderr.count("\n") == 1, refused.stderr
        nominal = ArmCalibration("ur5").checksum
        assert (
            f"planned for the nominal ur5 table (checksum {nominal}), the robot at "
            f"{mock.host} reports calibration {CALIBRATION.checksum}"
        ) in refused.stderr
        # planned for that very table: it streams
        done = urtraj_in("stream", "calibrated.csv", "--host", mock.host, "--quiet", cwd=cell)
    assert done.returncode == 0, done.stderr
    with running_mock() as mock:  # the nominal arm refuses the calibrated plan
        refused = urtraj_in("stream", "calibrated.csv", "--host", mock.host, "--quiet", cwd=cell)
    assert refused.returncode == 3
    assert f"planned for calibration {CALIBRATION.checksum}" in refused.stderr


def test_export_with_host_refuses_another_arm_and_writes_nothing(cell: Path) -> None:
    args = ["export", "urscript", "nominal.csv", "--controller", "cb3", "--out", "p.script"]
    with running_mock("--model", "ur3") as mock:
        refused = urtraj_in(*args, "--host", mock.host, cwd=cell)
        assert refused.returncode == 3 and refused.stderr.count("\n") == 1
        assert "reports a ur3" in refused.stderr and not (cell / "p.script").exists()
    with running_mock() as mock:
        done = urtraj_in(*args, "--host", mock.host, cwd=cell)
    assert done.returncode == 0, done.stderr
    assert (cell / "p.script").exists()


def test_an_unreachable_robot_is_a_controller_error(cell: Path) -> None:
    from tests.mockproc import fresh_host

    done = urtraj_in("stream", "nominal.csv", "--host", fresh_host(), "--quiet", cwd=cell)
    assert done.returncode == 4 and done.stderr.count("\n") == 1, done.stderr
    assert "cannot read the robot's model and calibration" in done.stderr
