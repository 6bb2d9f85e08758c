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


def test_the_check_has_a_section_per_run_and_splits_selected_from_fixed_lrs(monkeypatch):
    """verdict_check.md against a second base seed and the previous committed run: one section
    each, and the share of items that held at the selected lrs apart from those at a fixed lr."""
    import rsrl_research.compare as compare

    sel, fixed = ("1 robustness", "g", "l=0.2, beta=-0.1"), ("1 robustness", "g", "l=0.2, beta=-0.1, lr 0.01")
    runs = {"main": {sel: "supported", fixed: "n.s."},
            "seed100": {sel: "supported", fixed: "supported"},
            "previous": {sel: "n.s.", fixed: "n.s."}}
    monkeypatch.setattr(compare, "item_verdicts", lambda groups: runs[groups])
    text = compare.check_markdown_many("main", [("seed100", "seed100"), ("previous", "previous")], "main")
    first, second = text.split("## main vs seed100")[1].split("## main vs previous")
    assert "1 of 2 claim items" in first and "1 of 1 items at the selected lrs" in first
    assert "0 of 1 items at a fixed lr" in first
    assert "0 of 1 items at the selected lrs" in second and "1 of 1 items at a fixed lr" in second


def test_an_item_only_one_run_has_is_shown_but_not_counted(monkeypatch):
    """Against a previous run with one lr, the new run's other lrs are not flips."""
    import rsrl_research.compare as compare

    sel = ("1 robustness", "g", "l=0.2, beta=-0.1")
    at = {lr: ("1 robustness", "g", f"l=0.2, beta=-0.1, lr {lr}") for lr in ("0.001", "0.005")}
    runs = {"grid": {sel: "supported", at["0.001"]: "supported", at["0.005"]: "n.s."},
            "one_lr": {sel: "supported", at["0.005"]: "supported"}}
    monkeypatch.setattr(compare, "item_verdicts", lambda groups: runs[groups])
    text = compare.check_markdown_many("grid", [("one_lr", "one_lr")], "grid")
    assert "1 of 2 claim items" in text and "0 of 1 items at a fixed lr" in text
    assert "1 item(s) only in one run (not counted)" in text
    assert "| l=0.2, beta=-0.1, lr 0.001 | supported | - | only in one run |" in text


def test_a_difference_of_learning_rates_is_not_taken_for_a_difference_of_betas():
    """Beta changes nothing here, the lr does: lr 0.02 keeps CVaR_0.1 20 higher. If beta = -0.1
    happens to select lr 0.02 and beta = 0 lr 0.01, the report's (selected-lr) verdict says
    'supported'; the check's per-lr items compare the betas at one lr and say 'n.s.'."""
    from rsrl_research.compare import item_verdicts
    from rsrl_research.engine import GroupSpec

    spec = GroupSpec(env="CartPole", algorithm="r_reinforce", hidden=16, betas=[0.0, -0.1], lrs=[0.01, 0.02],
                     seeds=8, base_seed=0, train_episodes=40, test_episodes=50, test_lengths=[0.2, 0.5, 0.8],
                     nominal_length=0.5, max_episode_steps=200, length_convention="paper",
                     selection_window=10, moving_average=10, extreme_lengths=[0.2, 0.8], threshold=150.0)
    agents = spec.agents()
    rng = np.random.default_rng(0)
    train = np.full((spec.K, spec.train_episodes), 180.0) + rng.normal(0, 1, (spec.K, spec.train_episodes))
    episodes = rng.normal(150.0, 5.0, (spec.seeds, 3, spec.test_episodes))   # seed j's test episodes,
    test = np.stack([episodes[r["seed_index"]] for r in agents])                # the same for every config
    for r in agents:
        if r["lr"] == 0.02:
            test[r["agent"]] += 20.0                              # the lr's effect, for every beta
        # selection: beta -0.1 is best at lr 0.02, beta 0 at lr 0.01
        train[r["agent"], -10:] += 5.0 if (r["beta"] == -0.1) == (r["lr"] == 0.02) else 0.0
    group = {"spec": spec, "agents": agents, "train_returns": train, "test_returns": test}
    verdicts = item_verdicts([group])
    assert verdicts[("1 robustness", "cartpole_r_reinforce", "l=0.8, beta=-0.1")] == "supported"
    for lr in (0.01, 0.02):
        assert verdicts[("1 robustness", "cartpole_r_reinforce", f"l=0.8, beta=-0.1, lr {lr:g}")] == "n.s."
