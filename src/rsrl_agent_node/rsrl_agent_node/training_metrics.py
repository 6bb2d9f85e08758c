"""Training diagnostics as TensorBoard curves, for the agent node and `rsrl sweep` (no rclpy).

The batched agents expose the values of each agent's latest update (`agents.metrics`, keys
`algorithms.METRIC_NAMES`, float64 [K], NaN where a key does not apply) and how many updates
each agent has made (`agents.updates`, int64 [K]). R-AC updates at every step, the REINFORCE
family once per episode, so a curve per update would have 100x more points for one than for the
other. TensorBoard gets one point per agent per `every` training episodes instead:

    curves = TrainingCurves(K, every=1)
    ... after every observe():        curves.after_step(agents)
    ... when agents ids end episodes: for k, step, scalars in curves.episodes_ended(ids, returns, lengths, counts):
                                          runs.write(k, step, scalars)

A point holds `train/episode_return` and `train/episode_length` (the mean over the episodes of the
window) and `metrics/<name>`: the mean over the sampled updates of the window, except
`log_weight_min` (the minimum), `log_weight_max` (the maximum) and the learning rates (the last
value). The sample is every `sample`-th update of an agent (its update count a multiple of it):
the core computes the metrics when they are read, which costs about as much as a small update,
so an algorithm that updates at every step (R-AC) is sampled every SAMPLE_EVERY_STEP updates and
the REINFORCE family (an update per episode) at every update (sample_for()). Keys that do not apply to the algorithm (NaN) are left out. The x axis (TensorBoard's step)
is the agent's training episode count, as EpisodeSummary.training_episodes counts it.

TensorBoardRuns writes one run (a directory with an event file) per agent, named by run_name():
`r_ac_beta-0.001_lr0.00025_seed3`. tensorboard's writer checksums every record in pure Python
(~150 us for a point of 12 scalars here), which is why points are per episode window, not per update.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

RETURN_TAG = "train/episode_return"
LENGTH_TAG = "train/episode_length"
METRIC_PREFIX = "metrics/"
MINIMUM = ("log_weight_min",)
MAXIMUM = ("log_weight_max",)
LAST = ("lr_actor", "lr_critic")
SAMPLE_EVERY_STEP = 10   # updates between two reads for an algorithm that updates at every step


def sample_for(agents) -> int:
    """The sample of TrainingCurves for these agents: 1 for an update per episode, else SAMPLE_EVERY_STEP."""
    return SAMPLE_EVERY_STEP if getattr(agents, "updates_every_step", False) else 1


def run_name(algorithm: str, beta: float, lr_actor: float, seed: int) -> str:
    """The TensorBoard run of one agent: `r_ac_beta-0.001_lr0.00025_seed3`."""
    return f"{algorithm}_beta{float(beta):g}_lr{float(lr_actor):g}_seed{int(seed)}"


class TrainingCurves:
    """Per-agent aggregates of the metrics of the updates made over windows of `every` episodes."""

    def __init__(self, K: int, names: Sequence[str], every: int = 1, updates=None, sample: int = 1):
        """updates: the agents' update counts now (resumed agents); default 0. sample: take in the
        metrics of the updates whose count is a multiple of it."""
        if every < 1:
            raise ValueError(f"every must be >= 1 training episodes, got {every}")
        if sample < 1:
            raise ValueError(f"sample must be >= 1 updates, got {sample}")
        self.K, self.names, self.every, self.sample = int(K), tuple(names), int(every), int(sample)
        # agents.updates at the last after_step()
        self._seen = np.zeros(K, dtype=np.int64) if updates is None else np.array(updates, dtype=np.int64)
        # one row per metric name, one column per agent, so that a step is a few array operations
        kind = np.array([n in MINIMUM for n in self.names]), np.array([n in MAXIMUM for n in self.names]), \
            np.array([n in LAST for n in self.names])
        self._is_min, self._is_max, self._is_last = (k[:, None] for k in kind)
        self._is_mean = ~(self._is_min | self._is_max | self._is_last)
        self._start = np.where(self._is_min, math.inf, np.where(self._is_max, -math.inf, 0.0)).repeat(K, axis=1)
        self._total = self._start.copy()                             # [names, K]
        self._count = np.zeros((len(self.names), K), dtype=np.int64)   # finite values taken in
        self._returns = np.zeros(K)
        self._lengths = np.zeros(K)
        self._episodes = np.zeros(K, dtype=np.int64)

    def after_step(self, agents) -> None:
        """Take in the metrics of the agents whose last update since the last call is a sampled one
        (reads agents.metrics only if there is one)."""
        updates = np.asarray(agents.updates)
        new = (updates != self._seen) & (updates % self.sample == 0)
        self._seen = updates.copy()
        if not new.any():
            return
        metrics = agents.metrics
        value = np.stack([np.asarray(metrics[n], dtype=np.float64) for n in self.names])   # [names, K]
        fresh = new[None, :] & np.isfinite(value)
        total = self._total
        total[:] = np.where(fresh & self._is_mean, total + np.where(fresh, value, 0.0), total)
        total[:] = np.where(fresh & self._is_min, np.fmin(total, value), total)
        total[:] = np.where(fresh & self._is_max, np.fmax(total, value), total)
        total[:] = np.where(fresh & self._is_last, value, total)
        self._count += fresh

    def episodes_ended(self, ids, returns, lengths, counts) -> List[Tuple[int, int, Dict[str, float]]]:
        """Agents `ids` ended a training episode with these returns and lengths; counts are their
        training episode counts including it. Returns (agent, step, scalars) of every point due:
        each agent's counts that are multiples of `every`."""
        ids = np.asarray(ids, dtype=np.int64)
        counts = np.asarray(counts, dtype=np.int64)
        self._returns[ids] += np.asarray(returns, dtype=np.float64)
        self._lengths[ids] += np.asarray(lengths, dtype=np.float64)
        self._episodes[ids] += 1
        on_time = counts % self.every == 0
        due = ids[on_time]
        points = []
        for k, step in zip(due.tolist(), counts[on_time].tolist()):
            n_episodes = self._episodes[k]
            scalars = {RETURN_TAG: self._returns[k] / n_episodes, LENGTH_TAG: self._lengths[k] / n_episodes}
            for i, n in enumerate(self.names):
                count = self._count[i, k]
                if count:
                    value = self._total[i, k]
                    scalars[METRIC_PREFIX + n] = value / count if self._is_mean[i, 0] else value
            points.append((k, int(step), {tag: float(v) for tag, v in scalars.items()}))
        if len(due):
            self._total[:, due] = self._start[:, due]
            self._count[:, due] = 0
            self._returns[due] = 0.0
            self._lengths[due] = 0.0
            self._episodes[due] = 0
        return points


class TensorBoardRuns:
    """One TensorBoard run per agent: log_dir/<name>/events.out.tfevents.* (torch's SummaryWriter,
    the writer SB3 and CleanRL use). A point is one event holding all its scalars.

    purge_steps[k] (a resumed run): TensorBoard drops the points of agent k's earlier event files
    from that step on, so a run resumed from a checkpoint does not show the episodes after the
    checkpoint twice."""

    def __init__(self, log_dir, names: Sequence[str], purge_steps: Optional[Sequence[int]] = None,
                 flush_secs: int = 30):
        from torch.utils.tensorboard import SummaryWriter  # imports tensorboard (~1-2 s): only when used

        self.log_dir = Path(log_dir)
        self.paths = [self.log_dir / name for name in names]
        self.writers = [SummaryWriter(str(path), purge_step=None if purge_steps is None else int(purge_steps[k]),
                                      flush_secs=flush_secs)
                        for k, path in enumerate(self.paths)]

    def write(self, k: int, step: int, scalars: Dict[str, float]) -> None:
        from tensorboard.compat.proto.summary_pb2 import Summary

        writer = self.writers[k].file_writer   # SummaryWriter's own (None once closed)
        if writer is None:
            raise RuntimeError(f"the TensorBoard run {self.paths[k]} is closed")
        summary = Summary(value=[Summary.Value(tag=tag, simple_value=value) for tag, value in scalars.items()])
        writer.add_summary(summary, int(step))

    def add_text(self, k: int, tag: str, text: str) -> None:
        self.writers[k].add_text(tag, text, 0)

    def close(self) -> None:
        for writer in self.writers:
            writer.close()
