"""Counting frames on network interfaces, for the tests that prove traffic stays on loopback.

A raw AF_PACKET socket per interface (root, as tests run here and in CI) receives every frame
that interface carries; `FrameCapture` counts those its `match` accepts, in a thread.
"""
from __future__ import annotations

import socket
import threading
from pathlib import Path
from typing import Callable

ETH_P_ALL = 0x0003


def up_interfaces() -> list[str]:
    """Every interface that is not down, and loopback (whose state reads 'unknown')."""
    return [name for _, name in socket.if_nameindex()
            if name == "lo" or (Path("/sys/class/net") / name / "operstate").read_text().strip() != "down"]


class FrameCapture:
    def __init__(self, interface: str, match: Callable[[bytes], bool] = lambda frame: True):
        self.interface, self.match = interface, match
        self.count = 0
        self.sock = socket.socket(socket.AF_PACKET, socket.SOCK_RAW, socket.htons(ETH_P_ALL))
        self.sock.bind((interface, 0))
        self.sock.settimeout(0.2)
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        while not self.stop.is_set():
            try:
                frame = self.sock.recv(65535)
            except TimeoutError:
                continue
            if self.match(frame):
                self.count += 1

    def close(self) -> int:
        """Stop capturing; returns the number of matching frames."""
        self.stop.set()
        self.thread.join(2)
        self.sock.close()
        return self.count
