"""Find and start the installed executables the way `ros2 run robotics2_ros <exe>` does."""

import ast
import os
from pathlib import Path
import signal
import subprocess
import time

from ament_index_python.packages import get_package_prefix

PACKAGE = 'robotics2_ros'
REPO = Path(__file__).resolve().parents[1]


def declared_executables() -> dict:
    """Return the EXECUTABLES table of setup.py (name -> 'module:function') without running it."""
    tree = ast.parse((REPO / 'setup.py').read_text())
    for node in tree.body:
        if isinstance(node, ast.Assign) and getattr(node.targets[0], 'id', '') == 'EXECUTABLES':
            return ast.literal_eval(node.value)
    raise AssertionError('setup.py has no EXECUTABLES table')


def executable_path(name: str) -> Path:
    """Return PREFIX/lib/robotics2_ros/<name>, PREFIX from the ament index (as ros2run)."""
    return Path(get_package_prefix(PACKAGE)) / 'lib' / PACKAGE / name


def start(name: str, *args: str, ros_args=(), log_path=None, env=None) -> subprocess.Popen:
    """Start an installed executable as its own process (and process group)."""
    cmd = [str(executable_path(name)), *args]
    if ros_args:
        cmd += ['--ros-args', *ros_args]
    out = open(log_path, 'wb') if log_path else subprocess.DEVNULL
    return subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT,
                            env=dict(os.environ, **(env or {})), start_new_session=True)


def stop(proc: subprocess.Popen, sig=signal.SIGINT, timeout: float = 10.0) -> int:
    """Send ``sig`` and wait; kill after ``timeout``. Returns the exit code."""
    if proc.poll() is None:
        proc.send_signal(sig)
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)
    return proc.returncode


def wait_until(predicate, timeout: float, period: float = 0.02) -> bool:
    """Poll ``predicate`` until true or ``timeout`` seconds pass."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(period)
    return bool(predicate())


def exit_code_and_log(name: str, ros_args, log_path, timeout: float = 15.0):
    """Start ``name``, wait for it to exit on its own; return (exit code, log text).

    For start-up refusals: a process still running after ``timeout`` fails the caller's test
    (and is killed).
    """
    proc = start(name, ros_args=ros_args, log_path=log_path)
    try:
        assert wait_until(lambda: proc.poll() is not None, timeout=timeout), f'{name} did not exit'
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(5)
    return proc.returncode, Path(log_path).read_text(errors='replace')


