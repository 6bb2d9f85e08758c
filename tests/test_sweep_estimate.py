"""`rsrl sweep`'s time estimate (issue 32, item 12): a batch's wall time is its number of batched
steps times the seconds of one, measured on the machine before the estimate is printed. The step
count model is checked against the recorded runs in results/ (the slowest agent's steps), the
step timing against the engine's own loop."""
from __future__ import annotations

import glob
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]


def _recorded_groups():
    for path in sorted(glob.glob(str(REPO / "results" / "*" / "curves.npz"))):
        with np.load(path) as z:
            for key in z.files:
                if key.endswith("/train_returns"):
                    yield Path(path).parent.name, key.split("/")[0], z[key].astype(float)


@pytest.mark.parametrize("run, group, returns", list(_recorded_groups()), ids=lambda v: v if isinstance(v, str) else "")
def test_batched_step_count_is_within_1_5x_of_recorded_runs(run, group, returns):
    from rsrl_research.sweep import TRAIN_BATCH_FILL

    cap = 200
    # CartPole: +1 per step, so a return is the episode's length; Acrobot: -1 per step but the last
    lengths = returns if group.startswith("cartpole") else np.minimum(cap, 1.0 - returns)
    batched_steps = np.nansum(lengths, axis=1).max()   # the batch steps until its slowest agent is done
    # (an agent with a shorter budget than the group's longest is NaN after its own episodes)
    modelled = returns.shape[1] * cap * TRAIN_BATCH_FILL
    assert 1 / 1.5 <= modelled / batched_steps <= 1.5, (run, group, modelled, batched_steps)


def test_measured_step_seconds_predict_the_engines_own_loop():
    """The estimate's step time for a small group, against the engine's training loop timed on
    the same group right after (both on this machine, now): within 3x (the probe's random-policy
    episodes update more often than the loop it predicts; load on a shared machine moves both)."""
    import time

    import torch

    from rsrl_agent_node.local_loop import step as loop_step
    from rsrl_research.engine import group_specs, make_agents_for, make_train_env
    from rsrl_research.presets import PRESETS
    from rsrl_research.sweep import calibrated_seconds, measure_step_seconds

    torch.set_num_threads(1)
    spec = next(s for s in group_specs(PRESETS["quick"], ["CartPole"], ["r_reinforce"]))
    train_step, test_step = measure_step_seconds(spec, min_seconds=0.2)
    assert 0 < train_step < 1 and 0 < test_step < 1
    agents = make_agents_for(spec)
    env, obs = make_train_env(spec, [r["seed"] for r in spec.training_agents()])
    started, steps = time.perf_counter(), 300
    for _ in range(steps):
        obs = loop_step(agents, env, obs)[0]
    loop_step_s = (time.perf_counter() - started) / steps
    assert 1 / 3 <= train_step / loop_step_s <= 3, (train_step, loop_step_s)
    # and the estimate is that time over the modelled steps
    assert calibrated_seconds(spec, train_step, 0.0) == pytest.approx(
        spec.train_episodes * spec.max_episode_steps * 0.67 * train_step)
