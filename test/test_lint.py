"""Lint is part of the tests: ruff with the ament-like settings of ruff.toml."""

import shutil
import subprocess
import sys

from executables import REPO


def test_ruff_is_clean():
    ruff = shutil.which('ruff') or str((REPO / '.venv/bin/ruff'))
    result = subprocess.run([ruff, 'check', '--no-cache', '.'], cwd=REPO, capture_output=True,
                            text=True, timeout=120)
    assert result.returncode == 0, result.stdout + result.stderr


def test_scripts_are_valid_python():
    result = subprocess.run([sys.executable, '-m', 'py_compile', str(REPO / 'scripts/ros2run')],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
