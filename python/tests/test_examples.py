"""The examples in python/examples/ run and say what they should."""

from __future__ import annotations

import subprocess
import sys
from typing import List

from conftest import ROOT


def run_example(name: str, *args: str) -> List[str]:
    done = subprocess.run(
        [sys.executable, str(ROOT / "python" / "examples" / name), *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, done.stderr
    return done.stdout.splitlines()


def test_the_custom_controller_example_flies_the_pool_with_a_python_pd() -> None:
    lines = run_example("custom_controller.py")
    rmse = next(line.split() for line in lines if "tracking_rmse_m" in line)
    builtin, mine = float(rmse[1]), float(rmse[2])
    assert 0 < mine < 0.06 and 0 < builtin < 0.2


def test_the_random_agent_example_runs_episodes() -> None:
    lines = run_example("random_agent.py", "--episodes", "1")
    assert lines[0].startswith("episode 0: return") and lines[-1].endswith("steps/s")
    lines = run_example("random_agent.py", "--episodes", "2", "--num-envs", "2")
    assert lines[-1].startswith("2 sync envs:")
