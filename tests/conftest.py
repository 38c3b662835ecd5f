"""Shared fixtures: the paper's robot and trajectories."""

from __future__ import annotations

import pytest

from codegen.model.robot import default_robot
from codegen.motion.trajectory import TrajectoryParams, make


@pytest.fixture(scope="session")
def robot():
    return default_robot()


@pytest.fixture(scope="session")
def paper_params():
    return TrajectoryParams()


@pytest.fixture(scope="session", params=["quintic", "cycloid", "cubic"])
def any_trajectory(request, paper_params):
    return make(request.param, paper_params)


import subprocess
import sys


def run_cli(*args: str, cwd=None, input: str | None = None, timeout: float = 120) -> subprocess.CompletedProcess:
    """Run the real console entry point in a subprocess (exit codes and stderr as a user sees them)."""
    return subprocess.run(
        [sys.executable, "-c", "import cli; cli.entry()", *map(str, args)],
        capture_output=True, text=True, cwd=cwd, input=input, timeout=timeout,
    )


@pytest.fixture
def cli_run():
    return run_cli
