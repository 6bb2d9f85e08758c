"""Claim 2's verdict (REINFORCE without a baseline fails on more Acrobot seeds) and its check."""
import numpy as np

from rsrl_research.claims import failure_difference, verdict_acrobot
from rsrl_research.compare import check_markdown


def _failed(k, n):
    return np.r_[np.ones(k), np.zeros(n - k)]


def test_a_clear_gap_is_supported_and_equal_counts_are_not():
    d = failure_difference(_failed(15, 20), _failed(5, 20))
    assert d["estimate"] == 0.5 and 0.2 < d["low"] < 0.5 < d["high"] < 0.8 and d["supported"]
    assert verdict_acrobot({"difference": d}).startswith("SUPPORTED")
    same = failure_difference(_failed(6, 20), _failed(6, 20))
    assert not same["supported"] and not same["contradicted"] and same["low"] < 0 < same["high"]
    assert verdict_acrobot({"difference": same}).startswith("NOT SUPPORTED")
    worse = failure_difference(_failed(0, 20), _failed(12, 20))
    assert worse["contradicted"] and verdict_acrobot({"difference": worse}).startswith("CONTRADICTED")


def test_the_check_compares_verdicts_not_counts(monkeypatch):
    """Two runs with 15/20 vs 5/20 and 16/20 vs 4/20 failed seeds agree: both 'supported'."""
    import rsrl_research.compare as compare

    runs = {"a": {("2 acrobot", "acrobot", "x"): "supported (15/20, 5/20 failed)"},
            "b": {("2 acrobot", "acrobot", "x"): "supported (16/20, 4/20 failed)"},
            "c": {("2 acrobot", "acrobot", "x"): "n.s. (12/20, 6/20 failed)"}}
    monkeypatch.setattr(compare, "item_verdicts", lambda groups: runs[groups])
    assert "1 of 1 claim items" in check_markdown("a", "b", "a", "b")
    assert "0 of 1 claim items" in check_markdown("a", "c", "a", "c")
