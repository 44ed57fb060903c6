"""The hand-written stubs agree with the extension: mypy --strict on the
whole dexwm_py package and the typed example, and stubtest of the compiled
module against its .pyi."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_the_package_passes_mypy_strict() -> None:
    config = str(ROOT / "mypy.ini")
    out = subprocess.run(
        [sys.executable, "-m", "mypy", "--config-file", config, "--strict", "-p", "dexwm_py"],
        capture_output=True,
        text=True,
        cwd=ROOT,
    )
    assert out.returncode == 0, out.stdout + out.stderr


def test_typed_example_passes_mypy_strict_and_runs() -> None:
    example = ROOT / "examples" / "typed_usage.py"
    out = subprocess.run([sys.executable, "-m", "mypy", "--strict", str(example)], capture_output=True, text=True)
    assert out.returncode == 0, out.stdout + out.stderr
    run = subprocess.run([sys.executable, str(example)], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    assert "leap pushing: 1 step(s), object (1, 2, 3)" in run.stdout


def test_stubs_match_the_extension() -> None:
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "mypy.stubtest",
            "dexwm_py._dexwm",
            "--ignore-missing-stub",
            "--allowlist",
            str(ROOT / "tests" / "python" / "stubtest-allowlist.txt"),
        ],
        capture_output=True,
        text=True,
    )
    assert out.returncode == 0, out.stdout + out.stderr
