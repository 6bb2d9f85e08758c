"""Risk-sensitive RL with exponential criteria: batched R-REINFORCE, REINFORCE+baseline, R-AC.

Pure PyTorch (no rclpy). See weights.py for the maths, agents.py for the algorithms.
"""
from .agents import (
                     ALGORITHMS,
                     BatchedAgents,
                     RActorCritic,
                     ReinforceBaseline,
                     RReinforce,
                     canonical_algorithm,
                     make_agents,
)
from .batched_adam import BatchedAdam
from .checkpoint import CheckpointError, agents_from_state, latest_checkpoint, load, save
from .weights import phi

__all__ = ["ALGORITHMS", "BatchedAgents", "RActorCritic", "ReinforceBaseline", "RReinforce",
           "canonical_algorithm", "make_agents", "BatchedAdam", "CheckpointError", "agents_from_state", "latest_checkpoint",
           "load", "save", "phi"]
