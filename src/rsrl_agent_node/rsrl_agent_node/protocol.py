"""The agent side of the env <-> agent step protocol, as a pure core (no rclpy).

The agent node is a thin adapter around `OnlineAgent`: it reads an EnvStep message's arrays
(read_step) and `OnlineAgent.answer_step` returns the actions to send back and the
EpisodeRecords of the episodes that ended -- the same answers as `answer(entry)` entry by
entry. The calls it makes on the algorithm core are exactly those of local_loop.run_episodes
(act, observe, act, observe, ...), so a run over topics and an in-process run with the same
seeds end with the same parameters.

Protocol (per environment, lockstep):
- an episode starts with step 0; after answering (e, t) the agent expects (e, t + 1), or
  (e + 1, 0) after answering a terminated/truncated entry;
- a terminated/truncated entry is observed (its final observation is needed to bootstrap a
  truncation) and answered with action 0 *without* calling act() -- the env ignores that action,
  and not drawing keeps the core's random stream equal to the local loop's;
- a duplicate of the entry answered last (the env's resend) gets the same action again, with no
  learning and no new draw;
- anything else unexpected (an old episode, a gap in steps, a step 0 in the middle of an episode
  = env reset or restart) abandons the partial episode (core's abandon_episode: nothing is
  learnt from it), is counted by reason, and is still answered -- by a frozen copy of the
  policy, so the loop never deadlocks -- until the next step 0 resynchronises.
Actions are int64 for a discrete policy; for a Gaussian one (continuous kinds) each is a float64
row of the action size, clipped to the bounds (what Action.action_values carries), and the final
entry's ignored answer is a row of zeros.

In eval mode every environment is acted for by the frozen policy (FrozenPolicy), which samples
each episode from its own stream, episode_stream(agent seed, EnvStep.episode_seed): an eval
episode's actions depend on the two seeds only (docs/reproducibility.md). Only complete episodes
(seen from step 0) are reported. The rules per entry live in env_sync.py;
eval mode applies them to all the environments of a message at once (env_sync.EnvSyncTable).
"""
from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from typing import List, Optional, Tuple

import numpy as np

from .algorithms.policy import NumpyMLP
from .algorithms.rng import choose_actions, mixed_seeds, splitmix64, uniform_block
from .env_sync import DUPLICATE_KIND, NEXT, REASONS, RESTART, START, EnvSync, EnvSyncTable, RowMap, RowSync
from .episode_stats import EpisodeAccumulator, EpisodeRecord

MODE_SWITCH = "mode_switch"        # train <-> eval switch (abandons the partial episode)
RESUMED = "resumed"                # a partial episode inside a loaded checkpoint


class MalformedStep(ValueError):
    """An EnvStep whose arrays cannot be read as N consistent entries."""


@dataclass(frozen=True)
class Entry:
    env_id: int
    episode: int
    step: int
    observation: np.ndarray   # [D] float64
    reward: float
    terminated: bool
    truncated: bool
    pole_length: float
    episode_seed: int = 0     # EnvStep.episode_seed

    @property
    def done(self) -> bool:
        return self.terminated or self.truncated


@dataclass(frozen=True)
class StepArrays:
    """One EnvStep's entries as arrays (n entries, distinct environments)."""
    env_id: np.ndarray        # int64 [n]
    episode: np.ndarray       # int64 [n]
    step: np.ndarray          # int64 [n]
    observation: np.ndarray   # float64 [n, D]
    reward: np.ndarray        # float64 [n]
    terminated: np.ndarray    # bool [n]
    truncated: np.ndarray     # bool [n]
    pole_length: np.ndarray   # float64 [n]
    episode_seed: Optional[np.ndarray] = None   # uint64 [n] (None: 0 for every entry)

    def __post_init__(self) -> None:
        if self.episode_seed is None:
            object.__setattr__(self, "episode_seed", np.zeros(len(self.env_id), dtype=np.uint64))

    def __len__(self) -> int:
        return len(self.env_id)

    def entries(self) -> List[Entry]:
        seeds = self.episode_seed
        assert seeds is not None
        return [Entry(int(self.env_id[i]), int(self.episode[i]), int(self.step[i]), self.observation[i],
                      float(self.reward[i]), bool(self.terminated[i]), bool(self.truncated[i]),
                      float(self.pole_length[i]), int(seeds[i])) for i in range(len(self.env_id))]


def read_step(env_id, episode, step, observation_size, observation, reward, terminated, truncated,
              pole_length, expected_observation_size: int, episode_seed=None) -> StepArrays:
    """Check one EnvStep's arrays and return them as StepArrays; MalformedStep says what is wrong."""
    n = len(env_id)
    if n == 0:
        raise MalformedStep("no environments in the message")
    lengths = {"episode": len(episode), "step": len(step), "reward": len(reward),
               "terminated": len(terminated), "truncated": len(truncated), "pole_length": len(pole_length)}
    if episode_seed is not None and len(episode_seed) == 0:
        episode_seed = None   # a message written without the field (by hand): every episode seed 0
    if episode_seed is not None:
        lengths["episode_seed"] = len(episode_seed)
    bad = {k: v for k, v in lengths.items() if v != n}
    if bad:
        raise MalformedStep(f"arrays of different lengths: env_id {n}, " +
                            ", ".join(f"{k} {v}" for k, v in bad.items()))
    if int(observation_size) != int(expected_observation_size):
        raise MalformedStep(f"observation_size {observation_size}, but this agent's environment "
                            f"has {expected_observation_size}")
    obs = np.asarray(observation, dtype=np.float64)
    if obs.size != n * expected_observation_size:
        raise MalformedStep(f"observation has {obs.size} values, expected {n} x {expected_observation_size}")
    rew = np.asarray(reward, dtype=np.float64)
    if not (np.isfinite(obs).all() and np.isfinite(rew).all()):
        raise MalformedStep("observation or reward contains inf/NaN")
    ids = np.asarray(env_id, dtype=np.int64)
    if n > 1 and len(np.unique(ids)) != n:
        raise MalformedStep("an env_id appears twice")
    return StepArrays(ids, np.asarray(episode, dtype=np.int64), np.asarray(step, dtype=np.int64),
                      obs.reshape(n, expected_observation_size), rew, np.asarray(terminated, dtype=bool),
                      np.asarray(truncated, dtype=bool), np.asarray(pole_length, dtype=np.float64),
                      None if episode_seed is None else np.asarray(episode_seed, dtype=np.uint64))


UNIFORM_BLOCK = 64
_EPISODE_STREAM_TAG = np.uint64(0x45504953)   # "EPIS": an episode stream is never an agent's training stream


def episode_stream(agent_seed, episode_seed) -> np.ndarray:
    """The key of the sampling stream a policy with seed `agent_seed` uses in the episode whose
    seed is `episode_seed` (EnvStep.episode_seed): uint64, one per episode seed given.

    The rule every policy node follows in evaluation (docs/reproducibility.md): the action at
    step t of an episode uses uniform number t of this stream, uniform_block(key, t) (the
    project's counter-based numbers, rsrl_agent_node.algorithms.rng), so an episode's actions
    depend on (agent seed, episode seed) and its observations only -- not on how many episodes
    ran before, nor on timing. A node whose sampler cannot take uniforms (a torch distribution)
    seeds its generator with int(key) at the episode's step 0 instead.
    """
    seeds = np.atleast_1d(np.asarray(episode_seed, dtype=np.uint64))
    agent = mixed_seeds(np.array([int(agent_seed)], dtype=np.int64))[0]
    return splitmix64((agent ^ _EPISODE_STREAM_TAG) ^ splitmix64(seeds))


def episode_uniforms(keys: np.ndarray, steps) -> np.ndarray:
    """Uniform number `steps[i]` of episode stream `keys[i]` (float64 [n]): what step t samples with."""
    return uniform_block(np.asarray(keys, dtype=np.uint64), np.asarray(steps, dtype=np.int64), 1)[:, 0]


class FrozenPolicy:
    """The agent's policy frozen, acting for any number of environments, seeded per episode.

    The weights are one numpy copy of the agent's actor (policy.NumpyMLP), evaluated once for all
    environments of a message, refreshed when the agent learnt (whoever makes it learn calls
    invalidate(); OnlineAgent does after every observe() that updated or ended an episode). Its
    probabilities equal the core's torch ones to 1e-12 (tests/test_frozen_policy.py).
    Sampling: the action at step t of the episode with seed `episode_seed` uses uniform number t
    of episode_stream(agent seed, episode_seed) -- the same action for the same (episode seed,
    step, observation) whatever ran before, which is what makes an evaluation independent of
    timing. Greedy takes the most probable action (a Gaussian policy: the mean). A Gaussian
    policy with d action dimensions draws uniforms t d .. t d + d - 1 of the stream at step t.
    Each environment's row keeps the stream of
    its current episode with UNIFORM_BLOCK numbers drawn ahead (draw t is a pure function of
    (key, t), so drawing ahead changes no number).
    """

    def __init__(self, agents, greedy: bool = False):
        self.agents = agents
        self.greedy = bool(greedy)
        self._version: Optional[Tuple[int, int]] = None   # None: check whether the agent learnt (invalidate)
        self._checked: Optional[Tuple[int, int]] = None   # the (updates, episodes) the copy belongs to
        self._policy: Optional[NumpyMLP] = None           # the agent's actor at this version
        self._agent_seed: Optional[int] = None
        self._rows = RowMap()
        self._seed = np.zeros(0, dtype=np.uint64)         # per row: the episode seed of its stream,
        self._has_stream = np.zeros(0, dtype=bool)        # whether it has one yet,
        self._key = np.zeros(0, dtype=np.uint64)          # the stream's key,
        self._first = np.zeros(0, dtype=np.int64)         # and its pre-drawn block: draws
        self._block = np.zeros((0, UNIFORM_BLOCK))        # first .. first + UNIFORM_BLOCK - 1

    @property
    def agent_seed(self) -> int:
        if self._agent_seed is None:   # read once: a tensor read per action cost 20 us
            self._agent_seed = int(self.agents.seed[0])
        return self._agent_seed

    def invalidate(self) -> None:
        """The agent may have learnt (an update or an episode end): check at the next action."""
        self._version = None

    def _refresh(self) -> NumpyMLP:
        if self._version is None:   # something may have been learnt since the last check
            version = (int(self.agents.updates_done.sum()), int(self.agents.episodes_completed.sum()))
            if version != self._checked or self._policy is None:
                self._checked = version
                self._policy = self.agents.actor.numpy_copy(0)
            self._version = version
        assert self._policy is not None
        return self._policy

    def set_greedy(self, greedy: bool) -> None:
        self.greedy = bool(greedy)

    def act(self, env_id: int, observation: np.ndarray, episode_seed: int = 0, step: int = 0):
        """One environment's action: an int, or a continuous action's row."""
        action = self.act_many([env_id], np.asarray(observation)[None], [episode_seed], [step])[0]
        return action if self.agents.continuous else int(action)

    def act_many(self, env_ids, observations: np.ndarray, episode_seeds=None, steps=None) -> np.ndarray:
        """Actions (int64 [n]) for distinct environments env_ids at observations [n, D], at
        `steps` [n] of the episodes seeded `episode_seeds` [n] (default: seed 0, step 0)."""
        policy = self._refresh()
        n = len(env_ids)
        seeds = np.zeros(n, dtype=np.uint64) if episode_seeds is None else np.asarray(episode_seeds, dtype=np.uint64)
        at = np.zeros(n, dtype=np.int64) if steps is None else np.asarray(steps, dtype=np.int64)
        x = np.asarray(observations, dtype=np.float64).reshape(n, -1)
        if self.agents.continuous:
            return self._act_gaussian(policy, env_ids, x, seeds, at)
        return choose_actions(policy.probs(x), self._uniforms(env_ids, seeds, at), greedy=self.greedy)

    def _act_gaussian(self, policy: NumpyMLP, env_ids, x: np.ndarray, seeds: np.ndarray,
                      steps: np.ndarray) -> np.ndarray:
        """A Gaussian policy's actions [n, d] for the env (clipped): step t of an episode uses
        uniforms t d .. t d + d - 1 of its stream."""
        distribution, mean = self.agents.policy, policy.outputs(x)
        d = mean.shape[1]
        if self.greedy:
            return distribution.for_env(mean)
        u = np.stack([self._uniforms(env_ids, seeds, steps * d + j) for j in range(d)], axis=1)
        assert policy.log_std is not None   # a Gaussian policy's net holds it
        log_std = np.broadcast_to(policy.log_std, mean.shape)
        return distribution.for_env(distribution.sample(mean, log_std, u, greedy=False))

    def _uniforms(self, env_ids, seeds: np.ndarray, steps: np.ndarray) -> np.ndarray:
        """Uniform number steps[i] of the episode stream of seeds[i], from each row's block."""
        rows = self._rows.rows(env_ids)
        if len(self._rows) > len(self._seed):
            self._grow(len(self._rows))
        other = ~self._has_stream[rows] | (self._seed[rows] != seeds)
        if other.any():   # a new episode in these rows: its stream, nothing drawn yet
            changed = rows[other]
            self._seed[changed], self._has_stream[changed] = seeds[other], True
            self._key[changed] = episode_stream(self.agent_seed, seeds[other])
            self._first[changed] = -UNIFORM_BLOCK
        offset = steps - self._first[rows]
        outside = (offset < 0) | (offset >= UNIFORM_BLOCK)
        if outside.any():
            refill = rows[outside]
            self._block[refill] = uniform_block(self._key[refill], steps[outside], UNIFORM_BLOCK)
            self._first[refill] = steps[outside]
            offset[outside] = 0
        return self._block[rows, offset]

    def _grow(self, size: int) -> None:
        extra = size - len(self._seed)
        self._seed = np.concatenate([self._seed, np.zeros(extra, dtype=np.uint64)])
        self._has_stream = np.concatenate([self._has_stream, np.zeros(extra, dtype=bool)])
        self._key = np.concatenate([self._key, np.zeros(extra, dtype=np.uint64)])
        self._first = np.concatenate([self._first, np.full(extra, -UNIFORM_BLOCK, dtype=np.int64)])
        self._block = np.concatenate([self._block, np.zeros((extra, UNIFORM_BLOCK))])


class OnlineAgent:
    """One learning agent (K = 1) answering env entries; eval mode acts frozen for N envs."""

    def __init__(self, agents, gamma: float, mode: str = "train", greedy: bool = False):
        if agents.K != 1:
            raise ValueError(f"the online agent drives K = 1 agents, got K = {agents.K}")
        self.agents = agents
        self.gamma = float(gamma)
        self.frozen = FrozenPolicy(agents, greedy)
        self.mode = mode
        self.train_sync = EnvSync()
        self.train_episode = EpisodeAccumulator(gamma)
        self.continuous = bool(agents.continuous)
        policy = agents.policy
        # the answer to a final entry (ignored by the env): action 0, or a row of zeros
        self.no_action = np.zeros(policy.action_shape, dtype=policy.action_dtype)
        self.eval_table = EnvSyncTable(gamma, policy.action_shape, policy.action_dtype)   # eval: every environment's EnvSync + episode sums
        self.counts: Counter = Counter()      # unexpected entries by reason
        self.abandoned: Counter = Counter()   # training episodes abandoned by reason
        self.steps = 0                        # entries answered with a real action choice

    @property
    def training_episodes(self) -> int:
        return int(self.agents.episodes_completed[0])

    def abandon(self, reason: str) -> None:
        """Drop the partial training episode (nothing is learnt from it)."""
        if self.train_sync.in_episode or bool(self.agents.t[0] > 0) or bool(self.agents.pending[0]):
            self.agents.abandon_episode()
            self.abandoned[reason] += 1
        self.train_sync.desync()

    def set_mode(self, mode: str) -> None:
        if mode == self.mode:
            return
        self.abandon(MODE_SWITCH)
        self.eval_table.desync()
        self.mode = mode

    def answer(self, entry: Entry) -> Tuple[int, Optional[EpisodeRecord]]:
        """The action answering one entry, and the EpisodeRecord of the episode it ended (or None)."""
        if self.mode == "train":
            return self._answer_training(entry)
        actions, records = self._answer_eval(StepArrays(
            np.array([entry.env_id]), np.array([entry.episode]), np.array([entry.step]),
            np.asarray(entry.observation, dtype=np.float64)[None], np.array([entry.reward]),
            np.array([entry.terminated]), np.array([entry.truncated]), np.array([entry.pole_length]),
            np.array([entry.episode_seed], dtype=np.uint64)))
        return self._one(actions[0]), (records[0] if records else None)

    def _one(self, action):
        """One environment's action as answer() gives it: an int, or a continuous action's row."""
        return np.array(action, dtype=np.float64) if self.continuous else int(action)

    def answer_step(self, step: StepArrays) -> Tuple[np.ndarray, List[EpisodeRecord]]:
        """The actions (int64 [n]) answering every entry of one message, in its order, and the
        records of the episodes it ended. The same as answer() entry by entry; in eval mode all
        the message's environments are answered at once (EnvSyncTable, one policy evaluation)."""
        if self.mode == "train":
            answers = [self.answer(entry) for entry in step.entries()]
            return (np.array([a for a, _ in answers], dtype=self.no_action.dtype),
                    [r for _, r in answers if r is not None])
        return self._answer_eval(step)

    # --- training: the core learns ------------------------------------------------------------
    def _answer_training(self, x: Entry) -> Tuple[int, Optional[EpisodeRecord]]:
        sync = self.train_sync
        kind, reason = sync.classify(x.episode, x.step)
        if reason is not None:
            self.counts[reason] += 1
        if kind == "duplicate":
            assert sync.last is not None   # a duplicate of the entry answered last
            return sync.last[2], None
        if kind == "start":
            if reason == RESTART:
                self.abandon(RESTART)
            action = self._one(self.agents.act(x.observation[None]).numpy()[0])
            self.train_episode.start(x.pole_length)
            self.steps += 1
            sync.answered(x.episode, x.step, action, done=False, synced=True)
            return action, None
        if kind == "next":
            updated = self.agents.observe(np.array([x.reward], dtype=np.float64), x.observation[None],
                                          np.array([x.terminated]), np.array([x.truncated]))
            if x.done or bool(updated[0]):
                self.frozen.invalidate()   # new weights or a new episode count: fresh copies
            self.train_episode.add(x.reward)
            if x.done:
                record = self.train_episode.finish(x.env_id, x.episode, x.terminated, self.training_episodes)
                sync.answered(x.episode, x.step, self.no_action, done=True, synced=True)
                return self._one(self.no_action), record
            action = self._one(self.agents.act(x.observation[None]).numpy()[0])
            self.steps += 1
            sync.answered(x.episode, x.step, action, done=False, synced=True)
            return action, None
        # unexpected: never learn from the partial episode; keep the loop going frozen
        assert reason is not None   # classify() names the reason of every unexpected entry
        self.abandon(reason)
        action = self._one(self.no_action) if x.done else self.frozen.act(x.env_id, x.observation, x.episode_seed, x.step)
        sync.answered(x.episode, x.step, action, done=x.done, synced=False)
        return action, None

    # --- evaluation: frozen policy, every environment -----------------------------------------
    def _answer_eval(self, x: StepArrays) -> Tuple[np.ndarray, List[EpisodeRecord]]:
        """EnvSync's rules and EpisodeAccumulator's sums for every entry at once (EnvSyncTable);
        the frozen policy acts for the entries that are neither duplicates nor final."""
        table = self.eval_table
        rows = table.rows(x.env_id)
        if len(rows) == 1:
            return self._answer_eval_one(x, int(rows[0]))
        kind, reason = table.classify(rows, x.episode, x.step)
        if reason is not None:
            for code, count in zip(*np.unique(reason[reason != 0], return_counts=True)):
                self.counts[REASONS[code]] += int(count)
        duplicate = kind == DUPLICATE_KIND
        start, following = kind == START, kind == NEXT
        if start.any():
            table.start_episodes(rows[start], x.pole_length[start])
        if following.any():
            table.add_rewards(rows[following], x.reward[following])
        synced = start | following
        done = (x.terminated | x.truncated) & ~duplicate
        acting = ~duplicate & ~done
        if acting.all():   # the usual message: every environment acts
            actions = self.frozen.act_many(x.env_id, x.observation, x.episode_seed, x.step)
            self.steps += len(actions)
        else:
            actions = np.where(duplicate.reshape((-1,) + (1,) * len(self.no_action.shape)), table.last_action[rows],
                               self.no_action)
            if acting.any():
                seeds = x.episode_seed
                assert seeds is not None
                actions[acting] = self.frozen.act_many(x.env_id[acting], x.observation[acting],
                                                       seeds[acting], x.step[acting])
                self.steps += int(acting.sum())
        records = self._eval_records(x, np.flatnonzero(done & synced), rows)   # episodes seen from step 0
        if reason is None:   # no duplicates among them: every entry is answered
            table.answered(rows, x.episode, x.step, actions, done, synced)
        else:
            answering = ~duplicate
            table.answered(rows[answering], x.episode[answering], x.step[answering], actions[answering],
                           done[answering], synced[answering])
        return actions, records

    def _answer_eval_one(self, x: StepArrays, row: int) -> Tuple[np.ndarray, List[EpisodeRecord]]:
        """_answer_eval for a message of one environment: the rules on plain values (RowSync)."""
        table, sync = self.eval_table, RowSync(self.eval_table, row)
        e, t = int(x.episode[0]), int(x.step[0])
        kind, reason = sync.classify(e, t)
        if reason is not None:
            self.counts[reason] += 1
        if kind == "duplicate":
            assert sync.last is not None
            return np.array([sync.last[2]], dtype=self.no_action.dtype), []
        if kind == "start":
            table.start_episodes(row, x.pole_length[0])
        elif kind == "next":
            table.add_rewards(row, x.reward[0])
        synced = kind in ("start", "next")
        if x.terminated[0] or x.truncated[0]:
            sync.answered(e, t, self.no_action, done=True, synced=synced)
            return self.no_action[None].copy(), (self._eval_records(x, [0], [row]) if synced else [])
        actions = self.frozen.act_many(x.env_id, x.observation, x.episode_seed, x.step)
        self.steps += 1
        sync.answered(e, t, self._one(actions[0]), done=False, synced=synced)
        return actions, []

    def _eval_records(self, x: StepArrays, entries, rows) -> List[EpisodeRecord]:
        """The records of the episodes that these entries of x ended (their sums are in the
        table's rows; rows[i] is entry i's row)."""
        if len(entries) == 0:
            return []
        table, trained = self.eval_table, self.training_episodes
        at = np.asarray(rows)[entries]
        return [EpisodeRecord(env_id, episode, total, discounted, self.gamma, length, terminated, pole_length, trained)
                for env_id, episode, total, discounted, length, terminated, pole_length in zip(
                    x.env_id[entries].tolist(), x.episode[entries].tolist(), table.total[at].tolist(),
                    table.discounted[at].tolist(), table.length[at].tolist(), x.terminated[entries].tolist(),
                    table.pole_length[at].tolist())]
