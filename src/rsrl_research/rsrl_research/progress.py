"""Progress output of the long commands (`rsrl sweep`, `rsrl compare`).

A human at a terminal (the stream is a TTY) gets one tqdm bar per phase; logs, CI and tests (not a
TTY) get the plain rate-limited lines: phase, episodes done / total, agent-steps/s, elapsed, ETA.
"""
from __future__ import annotations

import math
import sys
import time
from typing import Any, Dict, Optional


def is_tty(stream) -> bool:
    """Whether `stream` is an interactive terminal (False for files, pipes and StringIO)."""
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):
        return False


def bar(total: int, desc: str, stream=None, unit: str = "it") -> Optional[Any]:
    """A tqdm bar on `stream` (default stderr) when it is a TTY, else None (print lines instead)."""
    stream = stream if stream is not None else sys.stderr
    if not is_tty(stream):
        return None
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, file=stream, unit=unit, dynamic_ncols=True)


# tqdm's default line less its episodes/s and its own ETA (the postfix has the slowest agent's):
# on an 80-100 column terminal the default leaves the bar itself one character.
BAR_FORMAT = "{desc}: {percentage:3.0f}%|{bar}| {n_fmt}/{total_fmt} ep [{elapsed}{postfix}]"


# ------------------------------------------------------------------ progress output
class SweepProgress:
    """Rate-limited progress lines: phase, episodes done / total, agent-steps/s, ETA; a tqdm bar per
    phase instead when the stream is a TTY (`tty` overrides the check)."""

    def __init__(self, stream=None, period: float = 10.0, tty: Optional[bool] = None):
        self.stream = stream if stream is not None else sys.stderr
        self.period = float(period)
        self._last = 0.0
        self.tty = is_tty(self.stream) if tty is None else bool(tty)
        self._bars: Dict[str, Any] = {}

    def __call__(self, label: str, done: float, total: float, agent_steps: int, elapsed: float,
                 force: bool = False, slowest: Optional[float] = None) -> None:
        """slowest: the fraction of its episodes the slowest agent has done. The batch steps until
        that agent finishes, so the ETA follows it (from the mean the ETA stalls in the tail,
        when the agents that fail -- long Acrobot episodes -- are all that is left)."""
        if self.tty:
            self._bar(label, done, total, agent_steps, elapsed, slowest)
            return
        now = time.monotonic()
        if not force and now - self._last < self.period:
            return
        self._last = now
        rate = agent_steps / elapsed if elapsed > 0 else 0.0
        frac = done / total if total else 1.0
        ahead = frac if slowest is None else slowest
        eta = elapsed * (1 - ahead) / ahead if ahead > 0 else float("nan")
        behind = "" if slowest is None else f", slowest agent {100 * slowest:.0f}%"
        print(f"[{label}] {int(done)}/{int(total)} episodes ({100 * frac:.1f}%){behind}, "
              f"{rate:,.0f} agent-steps/s, elapsed {_fmt(elapsed)}, ETA {_fmt(eta)}",
              file=self.stream, flush=True)

    def _bar(self, label: str, done: float, total: float, agent_steps: int, elapsed: float,
             slowest: Optional[float]) -> None:
        """The phase's tqdm bar (episodes), its postfix the agent-steps/s and the ETA of the slowest
        agent (tqdm's own ETA follows the mean); closed when the phase is complete."""
        from tqdm import tqdm

        b = self._bars.get(label)
        if b is None:
            b = self._bars[label] = tqdm(total=int(total), desc=label, file=self.stream, unit="ep",
                                         dynamic_ncols=True, initial=int(done), bar_format=BAR_FORMAT)
        rate = agent_steps / elapsed if elapsed > 0 else 0.0
        frac = done / total if total else 1.0
        ahead = frac if slowest is None else slowest
        eta = elapsed * (1 - ahead) / ahead if ahead > 0 else float("nan")
        # the ETA first: a narrow terminal cuts the line's end
        behind = "" if slowest is None else f" (slowest {100 * slowest:.0f}%)"
        b.set_postfix_str(f"ETA {_fmt(eta)}{behind}, {rate:,.0f} agent-steps/s", refresh=False)
        b.update(int(done) - b.n)
        if done >= total:
            b.close()
            del self._bars[label]


def _fmt(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "?"
    seconds = int(round(seconds))
    return f"{seconds // 3600}h{seconds // 60 % 60:02d}m{seconds % 60:02d}s" if seconds >= 3600 \
        else f"{seconds // 60}m{seconds % 60:02d}s"
