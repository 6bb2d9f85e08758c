"""The agent side of the env <-> agent step protocol, as a pure core (no rclpy).

The agent node is a thin adapter around `OnlineAgent`: every entry of an EnvStep message goes
through `OnlineAgent.answer(entry)`, which returns the action to send back and, when an episode
ended, its EpisodeRecord. The calls it makes on the algorithm core are exactly those of
local_loop.run_episodes (act, observe, act, observe, ...), so a run over topics and an in-process
run with the same seeds end with the same parameters.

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
In eval mode every environment is acted for by a frozen copy of the policy (one K = 1 copy per
environment: the core's act() takes [K, D] for K agents, so N environments need N copies);
only complete episodes (seen from step 0) are reported.
"""
from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

from .algorithms.policy import NumpyMLP
from .algorithms.rng import choose_actions, mixed_seeds, uniform_block
from .episode_stats import EpisodeAccumulator, EpisodeRecord

# EnvStep reasons counted per entry
DUPLICATE = "duplicate"            # the env's resend of the entry answered last
RESTART = "restart"                # step 0 in the middle of an episode (env reset / restarted)
EPISODE_JUMP = "episode_jump"      # a new episode with another id than expected (between episodes)
OLD_EPISODE = "old_episode"        # an entry of an episode before the current one
FUTURE_EPISODE = "future_episode"  # an entry of a later episode that did not start at step 0
GAP = "gap"                        # steps missing within the current episode
STALE_STEP = "stale_step"          # an older step of the current episode (not the last answered)
UNSYNCHRONISED = "unsynchronised"  # mid-episode entry while waiting for a step 0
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

    @property
    def done(self) -> bool:
        return self.terminated or self.truncated


def entries_from_arrays(env_id, episode, step, observation_size, observation, reward, terminated,
                        truncated, pole_length, expected_observation_size: int) -> List[Entry]:
    """Split one EnvStep's arrays into entries; MalformedStep says what is wrong."""
    n = len(env_id)
    lengths = {"episode": len(episode), "step": len(step), "reward": len(reward),
               "terminated": len(terminated), "truncated": len(truncated), "pole_length": len(pole_length)}
    if n == 0:
        raise MalformedStep("no environments in the message")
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
    obs = obs.reshape(n, expected_observation_size)
    rew = np.asarray(reward, dtype=np.float64)
    if not (np.isfinite(obs).all() and np.isfinite(rew).all()):
        raise MalformedStep("observation or reward contains inf/NaN")
    if len(set(int(i) for i in env_id)) != n:
        raise MalformedStep("an env_id appears twice")
    return [Entry(int(env_id[i]), int(episode[i]), int(step[i]), obs[i], float(rew[i]),
                  bool(terminated[i]), bool(truncated[i]), float(pole_length[i])) for i in range(n)]


class EnvSync:
    """Where one environment's episode stands from the agent's point of view."""

    def __init__(self) -> None:
        self.expected: Optional[Tuple[int, int]] = None   # None: waiting for a step 0
        self.last: Optional[Tuple[int, int, int]] = None  # (episode, step, action) answered last
        self.in_episode = False                           # an episode is being played from step 0

    def classify(self, e: int, t: int) -> Tuple[str, Optional[str]]:
        """('duplicate'|'next'|'start'|'unexpected', reason or None)."""
        if self.last is not None and (e, t) == self.last[:2]:
            return "duplicate", DUPLICATE
        if self.expected is not None and (e, t) == self.expected:
            return ("start" if t == 0 else "next"), None
        if t == 0:
            if self.in_episode:
                return "start", RESTART
            return "start", (EPISODE_JUMP if self.expected is not None else None)
        if self.expected is None:
            return "unexpected", UNSYNCHRONISED
        exp_e, exp_t = self.expected
        if e < exp_e:
            return "unexpected", OLD_EPISODE
        if e > exp_e:
            return "unexpected", FUTURE_EPISODE
        return "unexpected", (GAP if t > exp_t else STALE_STEP)

    def answered(self, e: int, t: int, action: int, done: bool, synced: bool) -> None:
        self.last = (e, t, int(action))
        if not synced:
            self.expected, self.in_episode = None, False
        elif done:
            self.expected, self.in_episode = (e + 1, 0), False
        else:
            self.expected, self.in_episode = (e, t + 1), True

    def desync(self) -> None:
        self.expected, self.in_episode = None, False


UNIFORM_BLOCK = 64
_NO_DRAWS = np.zeros(0)


class FrozenPolicy:
    """Frozen copies of the agent, one per environment, refreshed when the agent learnt.

    Environment i acts as a K = 1 copy of the agent whose seed is seed + i would (the core's
    act() with train off): the copy's weights are the agent's at the time, its sampling stream
    starts at the agent's draw counter then and advances by one per action (greedy too).
    A copy is only its draw counter here; the weights are one numpy copy of the agent's actor
    (policy.NumpyMLP), evaluated once for all environments of a message. Its probabilities equal
    the core's torch ones to 1e-12 and the draws are the same numbers, so the actions are the
    core's unless a probability lies within ~1e-15 of its uniform draw (tests/test_frozen_policy.py).
    Whoever makes the agent learn calls invalidate() afterwards (OnlineAgent does, after every
    observe() that updated or ended an episode); the copies are then rebuilt if the agent's
    update or episode count changed.
    """

    def __init__(self, agents, greedy: bool = False):
        self.agents = agents
        self.greedy = bool(greedy)
        self.copies: Dict[int, int] = {}     # env_id -> draw counter of its copy
        self._version: Optional[Tuple[int, int]] = None   # None: check whether the agent learnt (invalidate)
        self._checked: Optional[Tuple[int, int]] = None   # the (updates, episodes) the copies belong to
        self._policy: Optional[NumpyMLP] = None           # the agent's actor at this version
        self._mixed: Dict[int, np.ndarray] = {}
        self._uniforms: Dict[int, Tuple[int, np.ndarray]] = {}   # env_id -> (first counter, its draws)

    def invalidate(self) -> None:
        """The agent may have learnt (an update or an episode end): check at the next action."""
        self._version = None

    def _refresh(self) -> NumpyMLP:
        if self._version is None:   # something may have been learnt since the last check
            version = (int(self.agents.updates_done.sum()), int(self.agents.episodes_completed.sum()))
            if version != self._checked or self._policy is None:
                self.copies, self._checked = {}, version
                self._policy = self.agents.actor.numpy_copy(0)
            self._version = version
        assert self._policy is not None
        return self._policy

    def _counter(self, env_id: int) -> int:
        if env_id not in self.copies:
            self.copies[env_id] = int(self.agents.rng_counter[0])
            if env_id not in self._mixed:
                # environment i samples from its own counter-based stream (seed + i), weights unchanged
                self._mixed[env_id] = mixed_seeds(self.agents.seed[:1] + env_id)
        return self.copies[env_id]

    def set_greedy(self, greedy: bool) -> None:
        self.greedy = bool(greedy)

    def act(self, env_id: int, observation: np.ndarray) -> int:
        return int(self.act_many([env_id], np.asarray(observation)[None])[0])

    def act_many(self, env_ids: Sequence[int], observations: np.ndarray) -> np.ndarray:
        """Actions (int64 [n]) for distinct environments env_ids at observations [n, D]."""
        policy = self._refresh()
        n = len(env_ids)
        p = policy.probs(np.asarray(observations, dtype=np.float64).reshape(n, -1))
        u = np.array([self._uniform(i) for i in env_ids])
        return choose_actions(p, u, greedy=self.greedy)

    def _uniform(self, env_id: int) -> float:
        """The next draw of environment env_id's copy (drawn UNIFORM_BLOCK at a time: draw i is a
        pure function of (seed, i), so drawing ahead changes no number)."""
        counter = self._counter(env_id)
        first, block = self._uniforms.get(env_id, (-1, _NO_DRAWS))
        if not 0 <= counter - first < len(block):
            first, block = counter, uniform_block(self._mixed[env_id], np.array([counter]), UNIFORM_BLOCK)[0]
            self._uniforms[env_id] = (first, block)
        self.copies[env_id] = counter + 1
        return float(block[counter - first])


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
        self.eval_syncs: Dict[int, EnvSync] = {}
        self.eval_episodes: Dict[int, EpisodeAccumulator] = {}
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
        for sync in self.eval_syncs.values():
            sync.desync()
        self.mode = mode

    def answer(self, entry: Entry) -> Tuple[int, Optional[EpisodeRecord]]:
        if self.mode == "train":
            return self._answer_training(entry)
        return self._answer_eval(entry)

    def answer_all(self, entries: Sequence[Entry]) -> List[Tuple[int, Optional[EpisodeRecord]]]:
        """answer() for every entry of one message (distinct environments), in order.

        The same answers as calling answer() entry by entry; in eval mode the frozen policy
        acts for all the message's environments in one batched call."""
        if self.mode == "train" or len(entries) == 1:
            return [self.answer(entry) for entry in entries]
        no_action: Tuple[int, Optional[EpisodeRecord]] = (0, None)   # placeholder, filled below
        answers: List[Tuple[int, Optional[EpisodeRecord]]] = []
        acting = []                        # (position, entry, synced) of entries needing an action
        for x in entries:
            answer, synced = self._eval_bookkeeping(x)
            if answer is None:
                acting.append((len(answers), x, synced))
            answers.append(no_action if answer is None else answer)
        if acting:
            actions = self.frozen.act_many([x.env_id for _, x, _ in acting],
                                           np.stack([x.observation for _, x, _ in acting]))
            for (i, x, synced), action in zip(acting, actions):
                action = int(action)
                self.steps += 1
                self.eval_syncs[x.env_id].answered(x.episode, x.step, action, done=False, synced=synced)
                answers[i] = (action, None)
        return answers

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
            action = int(self.agents.act(x.observation[None])[0])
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
                sync.answered(x.episode, x.step, 0, done=True, synced=True)
                return 0, record
            action = int(self.agents.act(x.observation[None])[0])
            self.steps += 1
            sync.answered(x.episode, x.step, action, done=False, synced=True)
            return action, None
        # unexpected: never learn from the partial episode; keep the loop going frozen
        assert reason is not None   # classify() names the reason of every unexpected entry
        self.abandon(reason)
        action = 0 if x.done else self.frozen.act(x.env_id, x.observation)
        sync.answered(x.episode, x.step, action, done=x.done, synced=False)
        return action, None

    # --- evaluation: frozen policy, every environment -----------------------------------------
    def _answer_eval(self, x: Entry) -> Tuple[int, Optional[EpisodeRecord]]:
        answer, synced = self._eval_bookkeeping(x)
        if answer is not None:
            return answer
        action = self.frozen.act(x.env_id, x.observation)
        self.steps += 1
        self.eval_syncs[x.env_id].answered(x.episode, x.step, action, done=False, synced=synced)
        return action, None

    def _eval_bookkeeping(self, x: Entry) -> Tuple[Optional[Tuple[int, Optional[EpisodeRecord]]], bool]:
        """(answer, synced) of an eval entry; answer None: the frozen policy must act (then the
        caller records the action with eval_syncs[env_id].answered(..., synced))."""
        sync = self.eval_syncs.get(x.env_id)
        if sync is None:
            sync = self.eval_syncs[x.env_id] = EnvSync()
        episode = self.eval_episodes.get(x.env_id)
        if episode is None:
            episode = self.eval_episodes[x.env_id] = EpisodeAccumulator(self.gamma)
        kind, reason = sync.classify(x.episode, x.step)
        if reason is not None:
            self.counts[reason] += 1
        if kind == "duplicate":
            assert sync.last is not None
            return (sync.last[2], None), False
        if kind == "start":
            episode.start(x.pole_length)
        elif kind == "next":
            episode.add(x.reward)
        synced = kind in ("start", "next")
        if not x.done:
            return None, synced
        record = episode.finish(x.env_id, x.episode, x.terminated, self.training_episodes) if synced else None
        sync.answered(x.episode, x.step, 0, done=True, synced=synced)
        return (0, record), synced
