"""Training diagnostics without ROS: the per-episode aggregates, TensorBoard event files, `rsrl sweep --tensorboard`.

The event files are read back with tensorboard's own EventAccumulator (what `tensorboard --logdir`
reads). Runtime: a few seconds (the sweep trains 12 agents for 6 episodes).
"""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from rsrl_agent_node.training_metrics import LENGTH_TAG, RETURN_TAG, TensorBoardRuns, TrainingCurves, run_name

NAMES = ("actor_loss", "critic_loss", "log_weight_min", "log_weight_max", "lr_actor")


def scalars(run_dir):
    """{tag: [(step, value), ...]} of one TensorBoard run directory, every point kept."""
    from rsrl_research.tensorboard_log import read_scalars

    [(_, tags)] = read_scalars(run_dir).items()   # the run directory itself is the run "."
    return {tag: [(int(step), float(value)) for step, value in points] for tag, points in tags.items()}


class FakeAgents:
    """The metrics interface of the batched agents (agents.metrics, agents.updates), set by hand."""

    def __init__(self, K):
        self.updates = np.zeros(K, dtype=np.int64)
        self.values = {n: np.full(K, np.nan) for n in NAMES}
        self.reads = 0

    @property
    def metrics(self):
        self.reads += 1
        return {n: v.copy() for n, v in self.values.items()}

    def update(self, k, **values):
        self.updates[k] += 1
        for n in NAMES:
            self.values[n][k] = values.get(n, math.nan)


def test_curves_aggregate_the_updates_of_each_window_of_episodes():
    agents = FakeAgents(2)
    curves = TrainingCurves(2, NAMES, every=2)
    agents.update(0, actor_loss=1.0, log_weight_min=-1.0, log_weight_max=1.0, lr_actor=0.1)
    curves.after_step(agents)
    curves.after_step(agents)          # nobody updated: metrics not read again
    assert agents.reads == 1
    agents.update(0, actor_loss=3.0, log_weight_min=-5.0, log_weight_max=0.5, lr_actor=0.05)
    agents.update(1, actor_loss=10.0, log_weight_min=0.0, log_weight_max=2.0, lr_actor=0.2)
    curves.after_step(agents)
    assert curves.episodes_ended([0, 1], [10.0, 20.0], [10, 20], [1, 1]) == []   # every = 2: not yet due
    agents.update(0, actor_loss=5.0, log_weight_min=-2.0, log_weight_max=4.0, lr_actor=0.01)
    curves.after_step(agents)
    points = curves.episodes_ended([0], [30.0], [30], [2])
    assert points == [(0, 2, {RETURN_TAG: 20.0, LENGTH_TAG: 20.0, "metrics/actor_loss": 3.0,
                              "metrics/log_weight_min": -5.0, "metrics/log_weight_max": 4.0,
                              "metrics/lr_actor": 0.01})]   # critic_loss NaN throughout: left out
    # agent 0 starts a new window; agent 1's first episode stays in its window
    agents.update(1, actor_loss=20.0, log_weight_min=-1.0, log_weight_max=1.0, lr_actor=0.3)
    curves.after_step(agents)
    [(k, step, point)] = curves.episodes_ended([1], [40.0], [40], [2])
    assert (k, step) == (1, 2)
    assert point[RETURN_TAG] == 30.0 and point["metrics/actor_loss"] == 15.0
    assert point["metrics/log_weight_min"] == -1.0 and point["metrics/log_weight_max"] == 2.0
    agents.update(0, actor_loss=7.0)
    curves.after_step(agents)
    curves.episodes_ended([0], [1.0], [1], [3])
    [(_, _, point)] = curves.episodes_ended([0], [3.0], [3], [4])
    assert point == {RETURN_TAG: 2.0, LENGTH_TAG: 2.0, "metrics/actor_loss": 7.0}
    with pytest.raises(ValueError, match="every"):
        TrainingCurves(1, NAMES, every=0)


def test_curves_read_only_the_sampled_updates():
    agents = FakeAgents(1)
    curves = TrainingCurves(1, NAMES, sample=3)
    for loss in range(1, 8):   # updates 1..7: 3 and 6 are sampled
        agents.update(0, actor_loss=float(loss))
        curves.after_step(agents)
    assert agents.reads == 2
    [(_, _, point)] = curves.episodes_ended([0], [1.0], [7], [1])
    assert point["metrics/actor_loss"] == (3.0 + 6.0) / 2


def test_tensorboard_runs_hold_every_point(tmp_path):
    names = [run_name("r_ac", -0.001, 0.00025, 3), run_name("r_reinforce", 0.1, 0.01, 0)]
    assert names == ["r_ac_beta-0.001_lr0.00025_seed3", "r_reinforce_beta0.1_lr0.01_seed0"]
    runs = TensorBoardRuns(tmp_path, [f"cartpole/{n}" for n in names])
    for step in (1, 2, 3):
        runs.write(0, step, {RETURN_TAG: 10.0 * step, "metrics/entropy": 0.5 / step})
    runs.write(1, 5, {RETURN_TAG: -1.5})
    runs.close()
    first = scalars(tmp_path / "cartpole" / names[0])
    assert first[RETURN_TAG] == [(1, 10.0), (2, 20.0), (3, 30.0)]
    assert [s for s, _ in first["metrics/entropy"]] == [1, 2, 3]
    np.testing.assert_allclose([v for _, v in first["metrics/entropy"]], [0.5, 0.25, 0.5 / 3], rtol=1e-6)  # float32
    assert scalars(tmp_path / "cartpole" / names[1]) == {RETURN_TAG: [(5, -1.5)]}


def test_sweep_writes_one_tensorboard_run_per_agent(tmp_path):
    from test_sweep import run_cli, tiny_preset

    from rsrl_research import engine

    cfg = tmp_path / "cfg.json"
    cfg.write_text(json.dumps({"seeds": 2, "train_episodes": 6, "test_episodes": 2, "selection_window": 3,
                               "moving_average": 3, "checkpoint_every": 2}))
    out, tb = tmp_path / "run", tmp_path / "tb"
    assert run_cli(["--quick", "--config", str(cfg), "--out", str(out), "--algorithm", "r_ac", "--progress-period",
                    "0", "--tensorboard", str(tb), "--tensorboard-every", "3"]) == 0
    [spec] = engine.group_specs(tiny_preset(train=6, seeds=2), ["CartPole"], ["r_ac"])
    with np.load(out / spec.name / "train_returns.npz") as z:
        returns, lengths = z["returns"], z["lengths"]
    runs = sorted(p.relative_to(tb).as_posix() for p in tb.glob("*/*") if p.is_dir())
    expected = sorted(f"cartpole/r_ac_beta{a['beta']:g}_lr{a['lr']:g}_seed{a['seed']}" for a in spec.agents())
    assert runs == expected and len(runs) == spec.K == 12
    for k, agent in enumerate(spec.agents()):
        got = scalars(tb / "cartpole" / f"r_ac_beta{agent['beta']:g}_lr{agent['lr']:g}_seed{agent['seed']}")
        # a point every 3 episodes: the mean return and length of those 3
        assert [s for s, _ in got[RETURN_TAG]] == [3, 6]
        np.testing.assert_allclose([v for _, v in got[RETURN_TAG]], returns[k].reshape(2, 3).mean(1), rtol=1e-6)
        np.testing.assert_allclose([v for _, v in got[LENGTH_TAG]], lengths[k].reshape(2, 3).mean(1), rtol=1e-6)
        for name in ("actor_loss", "critic_loss", "td_error_abs", "entropy", "actor_grad_norm", "critic_grad_norm",
                     "lr_actor", "lr_critic"):
            values = [v for _, v in got[f"metrics/{name}"]]
            assert len(values) == 2 and np.isfinite(values).all(), name
        assert all(0.0 < v <= math.log(2) + 1e-6 for _, v in got["metrics/entropy"])   # two actions
        np.testing.assert_allclose([v for _, v in got["metrics/lr_actor"]], agent["lr"], rtol=1e-6)
        np.testing.assert_allclose([v for _, v in got["metrics/lr_critic"]], agent["lr"] * spec.critic_lr_ratio,
                                   rtol=1e-6)
    # a flag that cannot work with another is refused, not ignored
    assert run_cli(["--quick", "--out", str(tmp_path / "refused"), "--tensorboard", str(tb), "--ray"]) == 2
