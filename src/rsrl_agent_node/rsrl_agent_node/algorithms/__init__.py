"""Risk-sensitive RL with exponential criteria: batched R-REINFORCE, REINFORCE+baseline, R-AC.

Pure PyTorch (no rclpy). See weights.py for the maths, agents.py for the algorithms, registry.py
for adding one (a new file in this package is found here, by registry.discover()).
"""
from . import registry
from .agents import (
                     METRIC_NAMES,
                     BatchedAgents,
                     EpisodeBatch,
                     RActorCritic,
                     ReinforceBaseline,
                     RReinforce,
                     make_agents,
                     parameters_of,
)
from .batched_adam import BatchedAdam
from .checkpoint import CheckpointError, agents_from_state, latest_checkpoint, load, save
from .registry import algorithm_class, canonical_algorithm, register
from .weights import phi

registry.discover()
ALGORITHMS = registry.names()   # the built-in three first, then every registered file's

__all__ = ["ALGORITHMS", "METRIC_NAMES", "BatchedAgents", "EpisodeBatch", "RActorCritic", "ReinforceBaseline",
           "RReinforce", "algorithm_class", "canonical_algorithm", "make_agents", "parameters_of", "register",
           "BatchedAdam", "CheckpointError", "agents_from_state", "latest_checkpoint", "load", "save", "phi"]
