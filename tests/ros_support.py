"""Helpers for tests that run ROS nodes as separate processes over real DDS.

conftest.py has already confined DDS to localhost and a private domain id; child processes
inherit that environment. The test process itself must run under `source env.sh` (as
`make test` does) so that rclpy and the workspace's packages import.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from contextlib import contextmanager
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def node_executable(package: str, executable: str) -> str:
    """Find an executable the way `ros2 run PACKAGE EXECUTABLE` does: ament index -> lib/PKG/EXE."""
    from ament_index_python.packages import get_package_prefix

    path = Path(get_package_prefix(package)) / "lib" / package / executable
    if not (path.is_file() and os.access(path, os.X_OK)):
        raise FileNotFoundError(f"{path} is not an executable: is the workspace built?")
    return str(path)


class Process:
    """A child process with its output captured to a file, stopped like Ctrl-C would."""

    def __init__(self, args: list[str], log_path: Path, env: dict | None = None):
        self.args = args
        self.log_path = log_path
        self._log = open(log_path, "wb")
        self.popen = subprocess.Popen(
            args, stdout=self._log, stderr=subprocess.STDOUT, env=env or os.environ.copy(),
            start_new_session=True)

    @property
    def output(self) -> str:
        if not self._log.closed:
            self._log.flush()
        return self.log_path.read_text(errors="replace")

    def alive(self) -> bool:
        return self.popen.poll() is None

    def interrupt(self, timeout: float = 10.0) -> int:
        """SIGINT (Ctrl-C) and wait; SIGKILL if it does not stop in time. Returns the exit code."""
        if self.alive():
            os.killpg(self.popen.pid, signal.SIGINT)
            try:
                self.popen.wait(timeout)
            except subprocess.TimeoutExpired:
                self._kill_tree()
        self._log.close()
        return self.popen.returncode

    def kill(self) -> None:
        if self.alive():
            self._kill_tree()
        self._log.close()

    def _kill_tree(self) -> None:
        """SIGKILL the process group and every descendant. `rsrl launch`/`rsrl demo` start each node
        in a process group of its own (so that a terminal's Ctrl-C reaches only the launcher);
        killing the launcher's group alone would leave its nodes running into the next tests."""
        kill_descendants(self.popen.pid)
        try:
            os.killpg(self.popen.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        self.popen.wait(5)


def kill_descendants(pid: int) -> list[str]:
    """SIGKILL every descendant of pid (not pid itself); returns their command lines."""
    import psutil

    try:
        children = psutil.Process(pid).children(recursive=True)
    except psutil.NoSuchProcess:
        return []
    return _kill_all(children)


def _kill_all(procs) -> list[str]:
    """SIGKILL each psutil.Process, wait for them; returns their command lines."""
    import psutil

    killed = []
    for proc in procs:
        try:
            killed.append(" ".join(proc.cmdline())[:200])
            proc.kill()
        except psutil.NoSuchProcess:
            pass
    psutil.wait_procs(procs, timeout=5)
    return killed


SESSION_MARKER = "RSRL_TEST_SESSION"   # set by conftest; every process a test starts inherits it


def kill_session_orphans(session: str) -> list[str]:
    """SIGKILL every process outside this pytest's process tree that carries `session` in its
    environment: nodes whose launcher died were reparented to init and are no longer our
    descendants (a failing test once left such a graph running for 70 minutes)."""
    import psutil

    me = os.getpid()
    found = []
    for proc in psutil.process_iter(["pid"]):
        try:
            if proc.pid == me or proc.environ().get(SESSION_MARKER) != session:
                continue
            if me in [p.pid for p in proc.parents()]:
                continue                       # still ours: kill_descendants handles it
            found.append(proc)
        except (psutil.NoSuchProcess, psutil.AccessDenied, psutil.ZombieProcess):
            continue
    return _kill_all(found)


def start_node(package: str, executable: str, tmp_path: Path, ros_args: list[str] | None = None,
               name: str | None = None, env: dict | None = None) -> Process:
    """Start a node executable as `ros2 run` does; env: extra environment variables."""
    args = [node_executable(package, executable)]
    if ros_args:
        args += ["--ros-args", *ros_args]
    log = tmp_path / f"{name or executable}.log"
    return Process(args, log, env={**os.environ, **(env or {})})


def start_python(script: Path, tmp_path: Path, *script_args: str, name: str | None = None) -> Process:
    return Process([sys.executable, str(script), *script_args], tmp_path / f"{name or script.stem}.log")


@contextmanager
def spinning_node(name: str, namespace: str = ""):
    """An rclpy node of the test process, spun in a background thread."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node(name, namespace=namespace, context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    thread = threading.Thread(target=executor.spin, daemon=True)
    thread.start()
    try:
        yield node
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=context)
        thread.join(5)


def wait_for(predicate, timeout: float, what: str, poll: float = 0.02, process: Process | None = None):
    """Poll predicate() until truthy; fail with `what` (and the process log) on timeout."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        if process is not None and not process.alive():
            raise AssertionError(f"process exited while waiting for {what}:\n{process.output[-3000:]}")
        time.sleep(poll)
    log = f"\n--- process log ---\n{process.output[-3000:]}" if process is not None else ""
    raise AssertionError(f"timed out after {timeout}s waiting for {what}{log}")
