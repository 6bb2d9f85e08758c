"""Default hyperparameters per algorithm: the agent node's defaults, `rsrl launch`/`rsrl demo`'s,
and the README's examples. Each learns CartPole with the 200-step cap over 10 seeds; the figures
are measured by bench/bench_defaults.py (docs/testing.md "Defaults that learn").

R-AC's critic learns ten times faster than its actor and is four times wider (64 hidden units
against the actor's 16). With one lr for both (the authors' choice) Alg. 2 as derived here learns
slowly or not at all; with the actor faster than the critic (0.01 / 0.002, the old defaults) the
policy collapses to one action within a few hundred episodes; with a 16-unit critic 2-4 of 10
seeds that reached the 200 cap later fall back (a critic too small to fit v(s) near the cap).
docs/r_ac.md has the measurements.
"""
from __future__ import annotations

from typing import Dict

DEFAULTS: Dict[str, Dict[str, float]] = {
    "r_reinforce": {"lr_actor": 0.01, "lr_critic": 0.002, "critic_hidden": 0},   # no critic
    "reinforce_baseline": {"lr_actor": 0.01, "lr_critic": 0.01, "critic_hidden": 0},
    "r_ac": {"lr_actor": 0.00025, "lr_critic": 0.0025, "critic_hidden": 64},
}


# critic_hidden 0: the critic is as wide as the actor (`hidden`).


def defaults_for(algorithm: str) -> Dict[str, float]:
    """DEFAULTS of `algorithm`, or of the nearest built-in algorithm it derives from (a registered
    algorithm file inherits its parent's defaults), or plain 1e-3 learning rates."""
    from .registry import algorithm_class

    for cls in algorithm_class(algorithm).__mro__:
        name = getattr(cls, "algorithm", None)
        if name in DEFAULTS:
            return DEFAULTS[name]
    return {"lr_actor": 1e-3, "lr_critic": 1e-3, "critic_hidden": 0}


def describe_defaults(which: str) -> str:
    """'r_reinforce 0.01, reinforce_baseline 0.01, r_ac 0.00025' for which = "lr_actor" | "lr_critic"
    | "critic_hidden" (0 shown as "= hidden")."""
    def show(value: float) -> str:
        return "= hidden" if which == "critic_hidden" and value == 0 else f"{value:g}"
    return ", ".join(f"{algorithm} {show(values[which])}" for algorithm, values in DEFAULTS.items())
