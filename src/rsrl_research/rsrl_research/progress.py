"""Progress output of `rsrl sweep`: rate-limited lines with episodes done, agent-steps/s and ETA."""
from __future__ import annotations

import math
import time
from typing import Optional


# ------------------------------------------------------------------ progress output
class SweepProgress:
    """Rate-limited progress lines: phase, episodes done / total, agent-steps/s, ETA."""

    def __init__(self, stream=None, period: float = 10.0):
        import sys

        self.stream = stream if stream is not None else sys.stderr
        self.period = float(period)
        self._last = 0.0

    def __call__(self, label: str, done: float, total: float, agent_steps: int, elapsed: float,
                 force: bool = False, slowest: Optional[float] = None) -> None:
        """slowest: the fraction of its episodes the slowest agent has done. The batch steps until
        that agent finishes, so the ETA follows it (from the mean the ETA stalls in the tail,
        when the agents that fail -- long Acrobot episodes -- are all that is left)."""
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


def _fmt(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "?"
    seconds = int(round(seconds))
    return f"{seconds // 3600}h{seconds // 60 % 60:02d}m{seconds % 60:02d}s" if seconds >= 3600 \
        else f"{seconds // 60}m{seconds % 60:02d}s"
