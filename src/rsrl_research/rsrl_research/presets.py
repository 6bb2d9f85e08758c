"""Sweep protocols as plain data: which agents to train, how long, and how to test them.

A preset maps environment -> its settings and the algorithm groups to run on it. Each group
(one environment x one algorithm) becomes ONE BatchedAgents batch of
len(lrs) x len(betas) x seeds agents, trained together in one VectorEnv (one env per agent),
then tested together (every agent x every test episode at once, one pole length at a time).

`paper` is the paper's protocol (its Section "Experimental results", as the authors' public code
github MavridisChristos/RiskSensitiveRL runs it): 200-step cap, 2000 training episodes at the
nominal length, 1000 test episodes at each perturbed length, 10 seeds, gamma 0.99, Adam, hidden
16 (CartPole) / 64 (Acrobot), the "paper" length convention (only env.length / LINK_LENGTH_1
changes), the paper's learning-rate sets and the betas of the paper's figures, with Alg. 1 and
Alg. 2 as derived here (R-AC's critic 10x faster than its actor and 64 units wide). The paper
trains the risk-neutral OAC (CartPole R-AC at beta = 0) for 5,000 episodes, every other beta for
2,000: the group key `train_episodes_by_beta` ({"0.0": 5000}). `authors` asks for the authors'
released update of every algorithm (variant "authors") and applies their stop rule where their
code does (R-AC only). docs/reproducing_the_paper.md lists every difference from the paper and
from that code. Where the project's own defaults
differ (500-step v1 limit, physically consistent length) use --max-episode-steps 500 /
--length-convention consistent.

The paper picked "the best-performing learning rate ... across all algorithms" by visual
inspection of the learning curves. Here the choice is a stated rule (SELECTION): per
(algorithm, beta), the lr whose mean over seeds of the average training return over the last
`selection_window` training episodes is highest; ties go to the smaller lr. The seeds it is
chosen on are `selection_seeds` extra agents per (lr, beta), trained in the same batch and never
tested, whose seeds are disjoint from the measuring seeds (group_spec.py): choosing the lr on the
seeds that then measure the claims favours whichever beta those seeds happen to favour, and made
verdicts flip between base seeds. selection_seeds 0 chooses on the measuring seeds (the old
protocol). The report prints the lr each (algorithm, beta) got, and the lr the measuring seeds
would have chosen.
"""
from __future__ import annotations

import copy
import json
from pathlib import Path
from typing import Any, Dict

REINFORCE_LRS = [0.001, 0.003, 0.005, 0.007, 0.01]
AC_LRS = [0.0003, 0.0005, 0.0007, 0.001]

SELECTION = ("per (algorithm, beta): the learning rate with the highest mean over the selection seeds of the "
             "last-{window}-training-episode average return at the nominal length (each agent's own last "
             "episodes; ties -> smaller lr)")

_COMMON: Dict[str, Any] = {
    "seeds": 10,
    "base_seed": 0,
    "train_episodes": 2000,
    "test_episodes": 1000,
    "max_episode_steps": 200,
    "length_convention": "paper",
    "gamma": 0.99,
    "critic_lr_ratio": 1.0,        # lr_critic = ratio * lr_actor (the authors use one lr)
    "weight_form": "alg1",         # r_reinforce: "alg1" (1/beta) e^{beta R}, or "centred" (see weights.py)
    "selection_window": 100,
    "selection_seeds": 10,         # selection agents per (lr, beta), seeds disjoint from the measuring ones (0: none)
    "moving_average": 100,         # window of the training-curve moving average in the figures
    "test_policy": "sample",       # "sample" (stochastic frozen policy) or "greedy"
    "checkpoint_every": 100,       # episodes (mean per agent) between training checkpoints
}

# R-AC as derived here (Alg. 2, variant "paper") learns only with a critic faster than the actor,
# and holds the cap only with a critic wider than CartPole's 16-unit actor: see the diagnosis in
# docs/r_ac.md "why it collapsed". The authors use one lr and one width for both networks.
AC_CRITIC_LR_RATIO = 10.0
AC_CRITIC_HIDDEN = 64

PRESETS: Dict[str, Dict[str, Any]] = {
    "paper": {
        **_COMMON,
        "variant": "paper",            # every algorithm's derived update (r_ac: Alg. 2, 1/beta, Vbar = e^{beta v}, Vbar(terminal) = 1)
        "stop_learning_rule": False,   # the authors' stop-learning rule (stop_rule.py): off in our protocol
        "stop_rule_algorithms": None,  # ... on which groups when on (None: every group)
        "envs": {
            "CartPole": {
                "hidden": 16,
                "nominal_length": 0.5,
                "test_lengths": [0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8],
                "bb_lengths": [0.3, 0.5, 0.7],
                "extreme_lengths": [0.2, 0.8],
                "threshold": 150.0,  # claim 3: episodes until the moving average reaches it
                "cut_lr": 0,         # the authors' stop rule on CartPole: plateau only
                "goal": 200.0,
                "groups": {
                    "r_reinforce": {"betas": [0.0, -0.1, 0.1], "lrs": REINFORCE_LRS},
                    "r_ac": {"betas": [0.0, -0.001, 0.001, -0.005, 0.005, -0.01, 0.01],
                             "lrs": AC_LRS, "critic_lr_ratio": AC_CRITIC_LR_RATIO,
                             "critic_hidden": AC_CRITIC_HIDDEN,
                             # the paper's OAC (beta = 0) trains 5,000 episodes, the other betas 2,000
                             "train_episodes_by_beta": {"0.0": 5000}},
                },
            },
            "Acrobot": {
                "hidden": 64,
                "nominal_length": 1.0,
                "test_lengths": [0.7, 0.8, 0.9, 1.0, 1.1, 1.2, 1.3],
                "bb_lengths": [0.7, 1.0, 1.3],
                "extreme_lengths": [0.7, 1.3],
                "threshold": -100.0,
                "cut_lr": 1,         # the authors' stop rule on Acrobot: plateau, or 10 loops at the goal
                "goal": -100.0,
                "groups": {
                    "r_reinforce": {"betas": [0.0, -0.1, 0.1], "lrs": REINFORCE_LRS},
                    "reinforce_baseline": {"betas": [0.0], "lrs": REINFORCE_LRS},
                    "r_ac": {"betas": [0.0, -0.001, -0.01, 0.005, 0.1], "lrs": AC_LRS,
                             "critic_lr_ratio": AC_CRITIC_LR_RATIO,
                             "critic_hidden": AC_CRITIC_HIDDEN},      # = hidden here
                },
            },
        },
    },
}

# The authors' released code (github MavridisChristos/RiskSensitiveRL): the same protocol with every
# group on variant "authors" -- their R-AC update (Vbar(terminal) = 1e-15, |beta| actor scaling,
# linear critic) with one lr for actor and critic, and their R-REINFORCE / REINFORCE-with-baseline
# updates (weight beta e^{beta R_t}, averaged over steps, no gamma^t), make_agents(...,
# variant="authors") in the algorithm core (a core without one: group_specs refuses that group with
# the reason) -- and their stop-learning rule where their code has it: the R-AC path only
# (stop_rule_algorithms). See docs/reproducing_the_paper.md.
_authors = copy.deepcopy(PRESETS["paper"])
_authors.update({"variant": "authors", "stop_learning_rule": True, "stop_rule_algorithms": ["r_ac"]})
for _env in _authors["envs"].values():
    for _g in _env["groups"].values():
        _g["variant"] = "authors"
    _env["groups"]["r_ac"]["critic_lr_ratio"] = 1.0
    _env["groups"]["r_ac"].pop("critic_hidden")   # their critic is as wide as their actor
PRESETS["authors"] = _authors

# The same pipeline, small: 2 seeds (+ 2 selection seeds), 2 lrs, 3 betas, 400 training episodes for
# every beta, 100 test episodes per length.
_quick = copy.deepcopy(PRESETS["paper"])
_quick.update({"seeds": 2, "selection_seeds": 2, "train_episodes": 400, "test_episodes": 100,
               "selection_window": 50, "moving_average": 50, "checkpoint_every": 100})
_quick["envs"]["CartPole"]["threshold"] = 50.0
_quick["envs"]["Acrobot"]["threshold"] = -150.0
for _env in _quick["envs"].values():
    for _alg, _g in _env["groups"].items():
        _g["lrs"] = [0.01, 0.005] if _alg != "r_ac" else [0.001, 0.0007]
        _g["betas"] = _g["betas"][:3]
        _g.pop("train_episodes_by_beta", None)
_quick["default_envs"] = ["CartPole"]
PRESETS["quick"] = _quick
PRESETS["paper"]["default_envs"] = ["CartPole", "Acrobot"]

# Continuous control (issue 31 items 3-4): Gaussian-policy R-AC and R-REINFORCE on Pendulum and
# InvertedPendulum, trained at the nominal physics and tested over one named physical parameter
# (GroupSpec.sweep_parameter; the kind's parameters and units are in rsrl_common.env_spec).
# R-AC's settings are the best known ones (docs/continuous_learning.md: hidden 64, a 64-unit
# critic, lr_actor 0.0005, lr_critic 0.01, step sizes / (1 + n/1000); on InvertedPendulum at gamma
# 0.995 that reached a 100-episode average of 950 within 300,000 steps on 9 of 10 seeds at beta 0
# and 10 of 10 at -0.003 (at -0.01 it collapses: hence IP's betas); Pendulum, gamma 0.9, did not
# reach -250). One lr per group, so no selection agents.
# The claim-3 thresholds are the bench's targets (100-episode moving average). Claim 2 (Acrobot)
# does not apply. Another parameter: --sweep-parameter gravity --test-values 4.9 9.81 14.7 19.6
# (InvertedPendulum) or a --config with the env's sweep_parameter / test_values / nominal_value.
CONTINUOUS_AC = {"betas": [0.0, -0.01, 0.01], "lrs": [0.0005], "critic_lr_ratio": 20.0,
                 "critic_hidden": AC_CRITIC_HIDDEN, "lr_decay_episodes": 1000.0}
CONTINUOUS_REINFORCE = {"betas": [0.0, -0.01, 0.01], "lrs": [0.001]}
PRESETS["continuous"] = {
    **_COMMON,
    "selection_seeds": 0,
    "train_episodes": 1000,
    "test_episodes": 100,
    "variant": "paper",
    "stop_learning_rule": False,
    "stop_rule_algorithms": None,
    "envs": {
        "InvertedPendulum": {
            "hidden": 64,
            "max_episode_steps": 1000,     # gymnasium's InvertedPendulum-v5 limit
            "sweep_parameter": "pole_mass",   # kg; nominal 5.019 (the compiled model's)
            "nominal_value": 5.0,
            "test_values": [2.5, 5.0, 7.5, 10.0, 20.0],
            "bb_values": [2.5, 5.0, 20.0],
            "extreme_values": [2.5, 20.0],
            "threshold": 950.0,
            "gamma": 0.995,                # one gamma for beta = 0 and beta < 0 (docs/continuous_learning.md)
            "groups": {"r_ac": {**copy.deepcopy(CONTINUOUS_AC), "betas": [0.0, -0.003, 0.003]},
                       "r_reinforce": copy.deepcopy(CONTINUOUS_REINFORCE)},
        },
        "Pendulum": {
            "hidden": 64,
            "max_episode_steps": 200,      # gymnasium's Pendulum-v1 limit
            "gamma": 0.9,                  # learns faster than 0.99 / 0.98 here (docs/continuous_learning.md)
            "train_episodes": 2500,        # 500,000 steps: the bench's budget
            "sweep_parameter": "m",        # kg; nominal 1.0
            "nominal_value": 1.0,
            "test_values": [0.5, 0.75, 1.0, 1.25, 1.5],
            "bb_values": [0.5, 1.0, 1.5],
            "extreme_values": [0.5, 1.5],
            "threshold": -250.0,
            "groups": {"r_ac": copy.deepcopy(CONTINUOUS_AC), "r_reinforce": copy.deepcopy(CONTINUOUS_REINFORCE)},
        },
    },
    "default_envs": ["InvertedPendulum", "Pendulum"],
}


def load_preset(name: str, config_path: str | None = None) -> Dict[str, Any]:
    """A deep copy of preset `name`, with a JSON config file merged over it (dicts recursively)."""
    if name not in PRESETS:
        raise ValueError(f"unknown preset {name!r}; choose one of {sorted(PRESETS)}")
    preset = copy.deepcopy(PRESETS[name])
    if config_path:
        path = Path(config_path)
        try:
            override = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError) as e:
            raise ValueError(f"cannot read sweep config {path}: {e}") from e
        if not isinstance(override, dict):
            raise ValueError(f"sweep config {path} must hold a JSON object")
        _merge(preset, override)
    return preset


def _merge(dst: Dict[str, Any], src: Dict[str, Any]) -> None:
    for key, value in src.items():
        if isinstance(value, dict) and isinstance(dst.get(key), dict):
            _merge(dst[key], value)
        else:
            dst[key] = copy.deepcopy(value)
