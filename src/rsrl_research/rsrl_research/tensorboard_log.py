"""`rsrl sweep --tensorboard DIR`: TensorBoard curves of every agent's training, one run per agent.

    rsrl sweep --quick --tensorboard runs/tb            # then: tensorboard --logdir runs/tb

Agent k of a group is the run DIR/<env>/<algorithm>_beta<beta>_lr<lr>_seed<seed> (the agent
node's naming, rsrl_agent_node.training_metrics.run_name). Every `every` training episodes of an
agent it gets one point (TensorBoard step = its training episode count): the mean return and
length of those episodes and the metrics of the updates made in them (training_metrics.TrainingCurves:
R-AC's every tenth update, every update of the REINFORCE family).
A resumed sweep (the same --out) continues each run from its checkpoint: TensorBoard drops the
points the interrupted invocation wrote after it (purge_step).

read_scalars(DIR) gives every run's curves back as arrays (tensorboard's own reader), for a
diagnosis in a few lines of numpy (docs/training_metrics.md).
"""
from __future__ import annotations

from pathlib import Path
from typing import Dict, List, Optional

import numpy as np

DEFAULT_EVERY = 10   # episodes per point: tensorboard's writer costs ~150 us a point (bench/bench_metrics.py)


class GroupCurves:
    """The TensorBoard runs of one group's agents, fed by engine.train_group."""

    def __init__(self, log_dir: Path, spec, counts: np.ndarray, updates: np.ndarray, every: int, sample: int = 1):
        from rsrl_agent_node.algorithms import METRIC_NAMES
        from rsrl_agent_node.training_metrics import TensorBoardRuns, TrainingCurves, run_name

        # a run per measuring agent (agents 0 .. K-1 of the batch); the selection agents, which
        # only choose the lrs (group_spec.py), are tracked but not written
        rows = spec.agents()
        self.names = [f"{spec.env.lower()}/{run_name(spec.algorithm, r['beta'], r['lr'], r['seed'])}" for r in rows]
        counts = np.asarray(counts)[:len(rows)]
        updates = np.asarray(updates)
        resumed = bool(np.any(counts > 0))
        self.runs = TensorBoardRuns(log_dir, self.names, purge_steps=(counts + 1).tolist() if resumed else None)
        self.curves = TrainingCurves(len(updates), METRIC_NAMES, every=every, updates=updates, sample=sample)
        if not resumed:
            for k, r in enumerate(rows):
                self.runs.add_text(k, "hyperparameters", f"group {spec.name}: " + ", ".join(
                    f"{key} {value}" for key, value in r.items()) + f"; lr_critic {r['lr'] * spec.critic_lr_ratio:g}")

    def after_step(self, agents) -> None:
        self.curves.after_step(agents)

    def episodes_ended(self, ids, returns, lengths, counts) -> None:
        for k, step, scalars in self.curves.episodes_ended(ids, returns, lengths, counts):
            if k < len(self.names):
                self.runs.write(k, step, scalars)

    def close(self) -> None:
        self.runs.close()


class SweepTensorBoard:
    """What `rsrl sweep` passes to engine.run_group: opens each group's runs when its training
    starts (or resumes); close() closes them all."""

    def __init__(self, log_dir, every: int = DEFAULT_EVERY):
        if every < 1:
            raise ValueError(f"--tensorboard-every must be >= 1 episodes, got {every}")
        self.log_dir, self.every = Path(log_dir), int(every)
        self.groups: List[GroupCurves] = []

    def __call__(self, spec, counts, agents) -> Optional[GroupCurves]:
        from rsrl_agent_node.training_metrics import sample_for

        group = GroupCurves(self.log_dir, spec, np.asarray(counts), np.asarray(agents.updates), self.every,
                            sample_for(agents))
        self.groups.append(group)
        return group

    def close(self) -> None:
        for group in self.groups:
            group.close()
        self.groups.clear()


def read_scalars(log_dir) -> Dict[str, Dict[str, np.ndarray]]:
    """{run: {tag: float64 [n, 2] of (step, value)}} of every run under log_dir, every point kept
    (tensorboard's EventMultiplexer, which `tensorboard --logdir` uses; purged points dropped)."""
    from tensorboard.backend.event_processing.event_multiplexer import EventMultiplexer

    multiplexer = EventMultiplexer(size_guidance={"scalars": 0, "tensors": 0})
    multiplexer.AddRunsFromDirectory(str(log_dir))
    multiplexer.Reload()
    out: Dict[str, Dict[str, np.ndarray]] = {}
    for run in sorted(multiplexer.Runs()):
        acc = multiplexer.GetAccumulator(run)
        out[run] = {tag: np.array([(e.step, e.value) for e in acc.Scalars(tag)], dtype=np.float64).reshape(-1, 2)
                    for tag in acc.Tags()["scalars"]}
    return out
