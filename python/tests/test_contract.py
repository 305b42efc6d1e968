"""The issue's contract program (tests/contract.py, kept verbatim) runs as written."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from conftest import ROOT


def test_the_contract_program_runs_as_written() -> None:
    program = Path(__file__).with_name("contract.py")
    done = subprocess.run(
        [sys.executable, str(program)], cwd=ROOT, capture_output=True, text=True, timeout=600
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip().splitlines()[-1] == "ok"
