"""Episode bookkeeping shared by the agent node and the in-process loop (no rclpy, no torch).

The algorithm core learns; this module only *reports*: the undiscounted and discounted return
of an episode, its length, and a running mean of recent returns for progress logs.
"""
from __future__ import annotations

import math
import time
from collections import deque
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class EpisodeRecord:
    """One finished episode, as the node publishes it (EpisodeSummary) and local_loop returns it."""

    env_id: int
    episode: int
    episode_return: float
    discounted_return: float
    gamma: float
    length: int              # number of actions applied
    terminated: bool         # False: truncated by the step limit
    pole_length: float
    training_episodes: int   # training episodes the agent had completed when this one ended


class EpisodeAccumulator:
    """Sums sum_t r_t and sum_t gamma^t r_t over one episode, reward by reward."""

    def __init__(self, gamma: float):
        self.gamma = float(gamma)
        self.start(math.nan)

    def start(self, pole_length: float) -> None:
        self.pole_length = float(pole_length)
        self.total = 0.0
        self.discounted = 0.0
        self.discount = 1.0      # gamma^t of the next reward
        self.length = 0

    def add(self, reward: float) -> None:
        """Reward r_t of the t-th applied action (t = 0, 1, ...)."""
        self.total += float(reward)
        self.discounted += self.discount * float(reward)
        self.discount *= self.gamma
        self.length += 1

    def finish(self, env_id: int, episode: int, terminated: bool, training_episodes: int) -> EpisodeRecord:
        return EpisodeRecord(int(env_id), int(episode), self.total, self.discounted, self.gamma,
                             self.length, bool(terminated), self.pole_length, int(training_episodes))


class Progress:
    """Running mean of the last `window` returns and steps per second between reports."""

    def __init__(self, window: int = 20, clock=time.monotonic):
        self.returns: deque[float] = deque(maxlen=int(window))
        self.clock = clock
        self.steps = 0
        self._last_time = clock()
        self._last_steps = 0

    def add_steps(self, n: int = 1) -> None:
        self.steps += int(n)

    def add_return(self, value: float) -> None:
        self.returns.append(float(value))

    @property
    def running_mean(self) -> float:
        return sum(self.returns) / len(self.returns) if self.returns else math.nan

    def steps_per_second(self) -> float:
        """Steps per second since the previous call (restarts the measurement)."""
        now = self.clock()
        elapsed = now - self._last_time
        rate = (self.steps - self._last_steps) / elapsed if elapsed > 0 else math.nan
        self._last_time, self._last_steps = now, self.steps
        return rate


class EpisodeParameters:
    """The physical parameters each environment's current episode runs with, for its summary
    (EpisodeSummary.parameter_names / parameter_values). They change only at a reset, so the
    step 0 of an episode carries them (EnvStep.parameter_names / parameter_values)."""

    def __init__(self) -> None:
        self.at_start: dict = {}   # env_id -> (names, values) of its episode, from its step 0

    def note(self, env_ids, steps, pole_length, names, values) -> None:
        """One EnvStep's arrays: the episodes that start in it take the values of their row."""
        starts = np.flatnonzero(np.asarray(steps) == 0)
        if len(starts) == 0:
            return
        names, values = list(names), np.asarray(values, dtype=np.float64)
        n = len(env_ids)
        if not names or len(values) != len(names) * n:   # a publisher that does not send them
            names, values = ["pole_length"], np.asarray(pole_length, dtype=np.float64)
        values = values.reshape(n, len(names))
        for i in starts.tolist():
            self.at_start[int(env_ids[i])] = (names, values[i].tolist())

    def of(self, env_id: int, pole_length: float):
        """(names, values) of env_id's episode (just its pole length if no step 0 carried more)."""
        return self.at_start.get(int(env_id), (["pole_length"], [pole_length]))
