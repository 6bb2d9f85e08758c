"""The authors' stop-learning rule (their rsrl.py, option `cut_lr`), for K agents at once.

Their training loop runs loops of 10 episodes and averages the training return over each loop.
After every loop:
  * cut_lr >= 0 (their CartPole scripts use 0): learning stops for good once more than
    3 x 20 = 60 loop averages exist and the last 20 of them span less than 2 % of the return
    range (int(0.02 x 200) = 4 on both tasks' 200-step cap) -- a plateau;
  * cut_lr = 1 (their Acrobot scripts) also: once more than 20 exist and the last 10 all reach
    the goal (CartPole: the cap; Acrobot: >= -100).
A stopped agent keeps playing its training episodes with the frozen policy. A policy frozen on a
plateau cannot collapse later, nor recover: that is why the rule matters for the figures.
`cut_lr = -1` never stops (our protocol's default).
"""
from __future__ import annotations

import numpy as np

LOOP_EPISODES = 10
WINDOW_LOOPS = 20


class StopLearningRule:
    def __init__(self, num_agents: int, cut_lr: int, return_range: float, goal: float,
                 loop_episodes: int = LOOP_EPISODES, window_loops: int = WINDOW_LOOPS):
        if cut_lr not in (-1, 0, 1):
            raise ValueError(f"cut_lr must be -1 (never stop), 0 (plateau) or 1 (plateau or goal), got {cut_lr}")
        self.cut_lr = int(cut_lr)
        self.sensitivity = int(abs(return_range) * 0.02)        # the authors' int(): 4 for a range of 200
        self.goal = float(goal)
        self.loop_episodes, self.window = int(loop_episodes), int(window_loops)
        self.stopped = np.zeros(num_agents, dtype=bool)
        self.stopped_at_episode = np.full(num_agents, -1, dtype=np.int64)  # episodes played when it stopped
        self._loop_sum = np.zeros(num_agents)
        self._loop_count = np.zeros(num_agents, dtype=np.int64)
        self._episodes = np.zeros(num_agents, dtype=np.int64)
        self._loop_averages: list[list[float]] = [[] for _ in range(num_agents)]

    def add(self, k: int, episode_return: float) -> bool:
        """Record agent k's training return; True if agent k stops learning now."""
        self._episodes[k] += 1
        self._loop_sum[k] += episode_return
        self._loop_count[k] += 1
        if self._loop_count[k] < self.loop_episodes:
            return False
        averages = self._loop_averages[k]
        averages.append(self._loop_sum[k] / self._loop_count[k])
        self._loop_sum[k], self._loop_count[k] = 0.0, 0
        if self.cut_lr < 0 or self.stopped[k]:
            return False
        last = np.asarray(averages[-self.window:])
        plateau = len(averages) > 3 * self.window and float(last.max() - last.min()) < self.sensitivity
        at_goal = (self.cut_lr == 1 and len(averages) > self.window
                   and bool(np.all(np.asarray(averages[-(self.window // 2):]) >= self.goal)))
        if plateau or at_goal:
            self.stopped[k] = True
            self.stopped_at_episode[k] = self._episodes[k]
            return True
        return False
