"""`rsrl watch` as a user runs it: no display, a viewer URL where nothing listens, the web
viewer it starts (127.0.0.1 only, stopped with Ctrl-C). Issue 32, items 1 and 10."""
from __future__ import annotations

import os
import shutil
import socket
import subprocess
import time

import psutil
import pytest
from ros_support import Process, wait_for

RSRL = shutil.which("rsrl")
pytestmark = pytest.mark.skipif(RSRL is None, reason="`rsrl` is not installed (make setup)")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def viewers_on(port: int) -> list[psutil.Process]:
    found = []
    for proc in psutil.process_iter(["cmdline", "status"]):
        cmd = proc.info["cmdline"] or []
        if cmd and os.path.basename(cmd[0]) == "rerun" and str(port) in cmd:
            found.append(proc)
    return found


def run_watch(*args, env=None, timeout=30.0):
    started = time.monotonic()
    done = subprocess.run([RSRL, "watch", *args], capture_output=True, text=True, timeout=timeout,
                          env=env or os.environ.copy())
    return done, time.monotonic() - started


def test_without_a_display_it_names_the_alternatives_and_exits_2():
    port = free_port()
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY", "WAYLAND_SOCKET")}
    done, seconds = run_watch("--port", str(port), env=env)
    assert done.returncode == 2, done
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1, done.stderr
    assert "no display" in lines[0] and all(alt in lines[0] for alt in ("--save", "--connect", "--web"))
    assert "watching" not in done.stdout + done.stderr   # it never pretended to run
    assert seconds < 10, seconds
    assert viewers_on(port) == []                         # no viewer (nor a defunct one) left


def test_connect_to_a_url_where_nothing_listens_is_refused_at_once():
    port = free_port()
    done, seconds = run_watch("--connect", f"rerun+http://127.0.0.1:{port}/proxy")
    assert done.returncode == 2, done
    assert done.stderr.strip() == f"rsrl watch: error: --connect rerun+http://127.0.0.1:{port}/proxy: " \
                                  f"no viewer listens on 127.0.0.1:{port}"
    assert seconds < 10, seconds


def _other_addresses() -> list[str]:
    return [a.address for addrs in psutil.net_if_addrs().values() for a in addrs
            if a.family == socket.AF_INET and not a.address.startswith("127.")]


@pytest.mark.ros
def test_web_viewer_listens_on_loopback_only_and_ctrl_c_ends_both(tmp_path):
    from rsrl_bringup.viewer import quiet_viewer_environment

    grpc_port, web_port = free_port(), free_port()
    env = quiet_viewer_environment(tmp_path / "viewer")   # analytics and update check off
    watch = Process([RSRL, "watch", "--web", "--port", str(grpc_port), "--web-port", str(web_port)],
                    tmp_path / "watch.log", env=env)
    try:
        wait_for(lambda: "watching" in watch.output, 30, "rsrl watch to run", process=watch)
        assert f"http://127.0.0.1:{web_port}/" in watch.output
        listening = {(c.laddr.ip, c.laddr.port) for p in viewers_on(grpc_port)
                     for c in p.net_connections("tcp") if c.status == psutil.CONN_LISTEN}
        assert listening == {("127.0.0.1", grpc_port), ("127.0.0.1", web_port)}, listening
        for address in _other_addresses():   # not reachable from the machine's other interfaces
            with pytest.raises(OSError):
                socket.create_connection((address, web_port), timeout=1).close()
        started = time.monotonic()
        code = watch.interrupt(timeout=15)
        assert code == 0, watch.output
        assert time.monotonic() - started < 5
        wait_for(lambda: not [p for p in viewers_on(grpc_port) if p.status() != psutil.STATUS_ZOMBIE],
                 5, "the web viewer to stop")
    finally:
        watch.kill()
