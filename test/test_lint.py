"""Lint and type checks (ruff + mypy, configured in pyproject.toml) are part of the suite."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _run(*cmd: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", *cmd], cwd=ROOT, capture_output=True, text=True, timeout=600)


def test_ruff() -> None:
    r = _run("ruff", "check", ".")
    assert r.returncode == 0, f"ruff found problems:\n{r.stdout}{r.stderr}"


def test_mypy() -> None:
    r = _run("mypy")
    assert r.returncode == 0, f"mypy found problems:\n{r.stdout}{r.stderr}"
