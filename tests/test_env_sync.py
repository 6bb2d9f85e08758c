"""The agent's eval mode answers every environment of a message at once (env_sync.EnvSyncTable);
it must answer exactly as the per-entry rules (EnvSync + EpisodeAccumulator + one frozen action per
entry, the code the table replaced, kept below as the reference) on streams full of faults."""
from collections import Counter

import numpy as np
import pytest

from rsrl_agent_node.algorithms import make_agents
from rsrl_agent_node.env_sync import EnvSync, EnvSyncTable
from rsrl_agent_node.episode_stats import EpisodeAccumulator
from rsrl_agent_node.protocol import FrozenPolicy, OnlineAgent, StepArrays

GAMMA = 0.97


class PerEntryEval:
    """The eval rules entry by entry: one EnvSync and one EpisodeAccumulator per environment."""

    def __init__(self, agents):
        self.frozen = FrozenPolicy(agents)
        self.syncs, self.episodes, self.counts = {}, {}, Counter()
        self.training_episodes = int(agents.episodes_completed[0])

    def answer(self, env_id, e, t, obs, reward, terminated, truncated, pole_length, episode_seed):
        sync = self.syncs.setdefault(env_id, EnvSync())
        episode = self.episodes.setdefault(env_id, EpisodeAccumulator(GAMMA))
        kind, reason = sync.classify(e, t)
        if reason is not None:
            self.counts[reason] += 1
        if kind == "duplicate":
            return sync.last[2], None
        if kind == "start":
            episode.start(pole_length)
        elif kind == "next":
            episode.add(reward)
        synced = kind in ("start", "next")
        done = terminated or truncated
        if done:
            record = episode.finish(env_id, e, terminated, self.training_episodes) if synced else None
            sync.answered(e, t, 0, done=True, synced=synced)
            return 0, record
        action = self.frozen.act(env_id, obs, episode_seed, t)
        sync.answered(e, t, action, done=False, synced=synced)
        return action, None

    def desync(self):
        for sync in self.syncs.values():
            sync.desync()


def faulty_stream(rng, num_envs, messages):
    """Messages of random subsets of environments (any order), mostly the lockstep's next entries,
    with resends, gaps, old, skipped and future episodes, restarts, new ids and terminal entries."""
    position = {i: [0, 0] for i in range(num_envs)}   # env id -> (episode, step) it would send next
    for _ in range(messages):
        ids = rng.choice(num_envs + 3, size=rng.integers(1, num_envs + 1), replace=False)
        out = []
        for i in ids.tolist():
            e, t = position.setdefault(i, [int(rng.integers(0, 3)), 0])
            fault = rng.random()
            if fault < 0.04:
                t = max(0, t - 1)                        # resend
            elif fault < 0.05:
                t = max(0, t - 2)                        # stale step
            elif fault < 0.08:
                t += 2                                   # gap
            elif fault < 0.10:
                e -= 1                                   # old episode
            elif fault < 0.12:
                e, t = e + 2, 3                          # future episode, mid-way
            elif fault < 0.14:
                t = 0                                    # restart
            elif fault < 0.17 and t == 0:
                e += 1                                   # an episode skipped (a reset between)
            done = rng.random() < 0.08 and t > 0
            out.append((i, e, t, done))
            position[i] = [e + 1, 0] if done else [e, t + 1]
        yield out


@pytest.mark.parametrize("seed", range(4))
def test_table_answers_as_the_per_entry_rules(seed):
    rng = np.random.default_rng(seed)
    agents = make_agents("r_ac", 4, 2, 16, beta=-0.01, lr_actor=0.01, lr_critic=0.01, seed=seed)
    agents.actor.flat.data.mul_(8)   # sharp enough that both actions occur often
    online = OnlineAgent(agents, GAMMA, mode="eval")
    reference = PerEntryEval(agents)
    records_seen, actions_seen = 0, set()
    for m, entries in enumerate(faulty_stream(rng, 6, 1500)):
        n = len(entries)
        obs = rng.normal(size=(n, 4))
        reward = rng.random(n).round(2)
        terminated = np.array([d and rng.random() < 0.6 for *_, d in entries])
        truncated = np.array([d for *_, d in entries]) & ~terminated
        pole = rng.uniform(0.2, 0.8, n)
        seeds = np.array([1000 * i + e + 2**40 for i, e, *_ in entries], dtype=np.uint64)   # per episode
        step = StepArrays(np.array([x[0] for x in entries]), np.array([x[1] for x in entries]),
                          np.array([x[2] for x in entries]), obs, reward, terminated, truncated, pole, seeds)
        actions, records = online.answer_step(step)
        expected = [reference.answer(i, e, t, obs[k], float(reward[k]), bool(terminated[k]), bool(truncated[k]),
                                     float(pole[k]), int(seeds[k])) for k, (i, e, t, _) in enumerate(entries)]
        assert actions.tolist() == [a for a, _ in expected], m
        assert records == [r for _, r in expected if r is not None], m
        records_seen += len(records)
        actions_seen.update(actions.tolist())
        if m % 500 == 499:   # a mode switch and back: every environment waits for a step 0
            online.set_mode("train")
            online.set_mode("eval")
            reference.desync()
    assert dict(online.counts) == dict(reference.counts)
    # the stream must exercise what it claims to
    assert records_seen >= 100 and actions_seen == {0, 1}
    assert set(online.counts) == {"duplicate", "restart", "episode_jump", "old_episode", "future_episode",
                                  "gap", "stale_step", "unsynchronised"}, online.counts


def test_one_entry_answer_equals_the_table():
    """answer(entry) in eval mode goes through the same table as a many-entry message."""
    agents = make_agents("r_reinforce", 4, 2, 16, beta=-0.1, lr_actor=0.01, seed=3)
    online = OnlineAgent(agents, GAMMA, mode="eval")
    table = EnvSyncTable(GAMMA)
    assert online.eval_table.gamma == table.gamma
    from rsrl_agent_node.protocol import Entry
    obs = np.array([0.01, 0.0, -0.02, 0.0])
    online.answer(Entry(5, 0, 0, obs, 0.0, False, False, 0.4))
    online.answer(Entry(5, 0, 1, obs, 1.0, False, False, 0.4))
    action, record = online.answer(Entry(5, 0, 2, obs, 1.0, True, False, 0.4))
    assert action == 0 and record.length == 2 and record.episode_return == 2.0
    assert record.discounted_return == 1.0 + GAMMA and record.pole_length == 0.4


def test_episode_parameters_are_those_of_the_episodes_step_0():
    """The agent's summaries carry each episode's physical parameters: the row its step 0 had
    (EnvStep.parameter_values, row-major), not the values a later step or another env shows."""
    from rsrl_agent_node.episode_stats import EpisodeParameters
    table = EpisodeParameters()
    names = ["pole_length", "masspole"]
    table.note([0, 1], [0, 0], [0.5, 0.6], names, [0.5, 0.1, 0.6, 0.3])
    table.note([0, 1], [1, 0], [0.5, 0.7], names, [0.5, 0.9, 0.7, 0.2])   # env 0 mid-episode: ignored
    assert table.of(0, 0.5) == (names, [0.5, 0.1])
    assert table.of(1, 0.7) == (names, [0.7, 0.2])
    table.note([2], [0], [0.4], [], [])                                    # a publisher without them
    assert table.of(2, 0.4) == (["pole_length"], [0.4])
    assert table.of(5, 0.8) == (["pole_length"], [0.8])                    # never seen from step 0
