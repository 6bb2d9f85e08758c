"""Starting the Rerun viewer binary: on loopback, and (for tests, benchmarks, scripts) quiet.

Facts about the rerun-sdk 0.41 viewer this module relies on (checked with a packet capture,
tests/test_confinement.py):

- it binds 0.0.0.0 unless given ``--bind``; the SDK's ``rr.spawn()`` passes none, so the
  project starts the binary itself with ``--bind 127.0.0.1``;
- it sends usage analytics to tel.rerun.io unless ``rerun analytics disable`` was run with its
  ``XDG_CONFIG_HOME`` (the file ``rerun/analytics.json`` there);
- it asks api.github.com for the newest release at start-up unless the preference
  ``check_for_updates_on_startup`` (Settings: "Check for updates on startup") is off, and its
  welcome screen fetches the examples list from rerun.io unless ``enable_welcome_screen`` is
  off; both are app options saved in ``$XDG_DATA_HOME/rerun/app.ron``.

`quiet_viewer_environment()` makes a private config and data directory with all three off, for
viewers the project starts on its own behalf; a user's own viewer keeps the user's settings
(docs/rerun.md says how to turn them off).
"""
from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Dict, List, Optional

# The app options as the viewer stores them (a RON map of serialised strings); the viewer
# fills in every option not named here with its default and keeps these when it saves.
QUIET_APP_STATE = ('{\n    "app": "(app_options:(check_for_updates_on_startup:false,'
                   'enable_welcome_screen:false))",\n}\n')
NO_DISPLAY_VARIABLES = ("DISPLAY", "WAYLAND_DISPLAY", "WAYLAND_SOCKET")


def rerun_binary() -> str:
    """The viewer binary of the installed rerun-sdk (not the Python wrapper `rerun`, which
    drops the viewer's exit code and, when signalled, leaves the binary running)."""
    if os.environ.get("RERUN_CLI_PATH"):
        return os.environ["RERUN_CLI_PATH"]
    import rerun_cli

    exe = Path(rerun_cli.__file__).parent / ("rerun.exe" if sys.platform.startswith("win") else "rerun")
    if not exe.exists():
        raise FileNotFoundError(f"the Rerun viewer binary is missing ({exe})")
    return str(exe)


def has_display(environ=None) -> bool:
    """Whether a native window can open: on Linux the viewer (winit) needs X11 or Wayland."""
    environ = os.environ if environ is None else environ
    if not sys.platform.startswith("linux"):
        return True
    return any(environ.get(name) for name in NO_DISPLAY_VARIABLES)


def quiet_viewer_environment(root: Path, base: Optional[Dict[str, str]] = None) -> Dict[str, str]:
    """An environment for a viewer that sends nothing off the machine: its own config and data
    directories under `root`, analytics disabled, no update check, no welcome screen."""
    env = dict(os.environ if base is None else base)
    root = Path(root)
    env["XDG_CONFIG_HOME"] = str(root / "config")
    env["XDG_DATA_HOME"] = str(root / "data")
    env.setdefault("XDG_RUNTIME_DIR", str(root / "run"))
    for name in ("XDG_CONFIG_HOME", "XDG_DATA_HOME", "XDG_RUNTIME_DIR"):
        Path(env[name]).mkdir(parents=True, exist_ok=True, mode=0o700)
    (root / "data" / "rerun").mkdir(parents=True, exist_ok=True)
    state = root / "data" / "rerun" / "app.ron"
    if not state.exists():
        state.write_text(QUIET_APP_STATE)
    if not (root / "config" / "rerun" / "analytics.json").exists():
        subprocess.run([rerun_binary(), "analytics", "disable"], env=env, stdin=subprocess.DEVNULL,
                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, timeout=30, check=True)
    return env


def viewer_command(port: int, bind: str = "127.0.0.1", memory_limit: str = "25%",
                   web_port: Optional[int] = None, extra: Optional[List[str]] = None) -> List[str]:
    """The viewer's command line: native, or with `web_port` a web viewer served over HTTP."""
    cmd = [rerun_binary(), "--bind", bind, "--port", str(port), "--memory-limit", memory_limit]
    if web_port is not None:
        cmd += ["--serve-web", "--web-viewer-port", str(web_port)]
    return cmd + list(extra or [])


def listening(host: str, port: int) -> bool:
    try:
        with socket.create_connection((host, port), timeout=0.2):
            return True
    except OSError:
        return False


def wait_until_listening(proc: subprocess.Popen, host: str, port: int, timeout: float) -> Optional[str]:
    """None once `proc` accepts connections on host:port, else why not (it exited, or the time
    ran out)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            return f"the viewer exited with code {proc.returncode}"
        if listening(host, port):
            return None
        time.sleep(0.1)
    return f"the viewer did not listen on {host}:{port} within {timeout:g} s"
