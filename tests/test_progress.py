"""rsrl_research.progress: a tqdm bar per phase on a terminal, the plain lines everywhere else."""
from __future__ import annotations

import io

from rsrl_research.progress import SweepProgress, bar, is_tty


class FakeTerminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_not_a_tty_gives_the_plain_lines():
    out = io.StringIO()
    assert not is_tty(out) and bar(10, "x", out) is None
    progress = SweepProgress(stream=out, period=0.0)
    assert not progress.tty
    progress("g train", 5, 10, 100, 1.0)
    assert out.getvalue().startswith("[g train] 5/10 episodes (50.0%)")


def test_a_tty_gets_one_bar_per_phase_closed_at_its_end():
    out = FakeTerminal()
    progress = SweepProgress(stream=out, period=10.0)
    assert progress.tty
    progress("g train", 5, 10, 100, 1.0, slowest=0.4)
    progress("g train", 10, 10, 200, 2.0, force=True, slowest=1.0)
    text = out.getvalue()
    assert "[g train]" not in text                      # no plain line
    assert "g train" in text and "10/10" in text and "agent-steps/s" in text
    assert progress._bars == {}                          # the finished phase's bar is closed
    b = bar(3, "compare", out, unit="seed")
    assert b is not None
    b.update(3)
    b.close()
    assert "3/3" in out.getvalue()
