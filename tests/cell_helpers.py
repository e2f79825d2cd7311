"""Shared by the real-cells tests: a short ``paper-tool`` cell and the CLI in a folder."""

from __future__ import annotations

import os
import subprocess
import sys
from importlib import resources
from pathlib import Path

from .mockproc import REPO_ROOT, TIMEOUT_UNIT_S


def two_pose_cell() -> str:
    """``paper-tool`` cut to its first two key poses (a short run, same cell)."""
    text = (resources.files("planner") / "scenarios" / "paper-tool.toml").read_text()
    blocks = text.split("[[path.key_pose]]")
    tail = blocks[-1][blocks[-1].index("[limits.joint]") :]
    return "[[path.key_pose]]".join(blocks[:3]) + tail


def urtraj_in(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    """``python -m urtraj.cli ARGS`` run in ``cwd`` with this checkout first on the path."""
    return subprocess.run(
        [sys.executable, "-m", "urtraj.cli", *args], cwd=cwd, capture_output=True, text=True,
        timeout=20 * TIMEOUT_UNIT_S, env={**os.environ, "PYTHONPATH": str(REPO_ROOT)},
    )  # fmt: skip
