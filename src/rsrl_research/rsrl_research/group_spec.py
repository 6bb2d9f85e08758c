"""A group of `rsrl sweep` (one environment x one algorithm) and its seeds (pure: numpy, no rclpy).

`GroupSpec` is the group: its grid of learning rates x betas x seeds, episodes, pole lengths and the
algorithm's settings; `group_specs` builds the groups of a preset, `validate` checks one,
`make_agents_for` / `make_train_env` make its batch of agents and its training VectorEnv.

Agents: the group's batch holds two kinds, trained together in one VectorEnv (the same code path):
    measuring agents  role "measure", agent 0 .. K-1 (lr outer, beta, seed index inner): trained,
                      then tested; every claim, table row and figure uses them
    selection agents  role "selection", agent K .. K_train-1 (same order, selection index j inner),
                      `selection_seeds` of them per (lr, beta): trained only, never tested; each
                      beta's learning rate is chosen on their training returns (claims.select_lrs),
                      so the seeds that measure a claim never chose its lr. selection_seeds 0: none,
                      the lr is chosen on the measuring agents (the old protocol, and every folder
                      written before selection agents existed).

Seeds (so that agent k of a batch draws the random numbers of a single-agent run with the same
seed; None of them depends on K or on the position of the agent in the batch):
    agent seed        s = base_seed + seed_index           (same for every lr/beta: common init)
    selection agent   s = base_seed + SELECTION_SEED_OFFSET + j (j < selection_seeds), disjoint from
                      the measuring seeds since seeds <= SELECTION_SEED_OFFSET (validate)
    training env      gymnasium reset stream of seed TRAIN_ENV_OFFSET + s
    test episode e    env seed and sampling seed evaluation_seed(s, length_index, e)

Training budget: agent k trains spec.episodes_for(beta_k) episodes -- train_episodes, or the
group's train_episodes_by_beta entry for its beta (the paper trains CartPole's risk-neutral R-AC
5,000 episodes). The batch steps until every agent has its own episodes; the training returns are
[K_train, max_train_episodes], NaN after an agent's budget.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np

TRAIN_ENV_OFFSET = 1 << 32
SELECTION_SEED_OFFSET = 10_000   # selection agent j: seed base_seed + 10_000 + j
_TEST_OFFSET = 1 << 48
_SAMPLING_TAG = 0x5EED5A3D


def derive_seed(base_seed: int, seed_index: int) -> int:
    """The agent seed of seed index j: base_seed + j (non-negative; shared by all lrs/betas)."""
    s = int(base_seed) + int(seed_index)
    if s < 0:
        raise ValueError(f"seeds must be non-negative, got base {base_seed} + index {seed_index}")
    return s


def evaluation_seed(agent_seed: int, length_index: int, episode: int) -> int:
    """Env/sampling seed of test episode `episode` at test length number `length_index`."""
    return _TEST_OFFSET + ((int(agent_seed) * 64 + int(length_index)) << 20) + int(episode)


@dataclass
class GroupSpec:
    """Everything one batch (one env x one algorithm) needs; built from a preset by group_specs()."""

    env: str
    algorithm: str
    hidden: int
    betas: List[float]
    lrs: List[float]
    seeds: int
    base_seed: int
    train_episodes: int
    test_episodes: int
    test_lengths: List[float]
    nominal_length: float
    max_episode_steps: int
    length_convention: str
    gamma: float = 0.99
    critic_lr_ratio: float = 1.0
    variant: str = "paper"          # the algorithm's variant (variants_of): "paper" or "authors" (their code)
    critic_hidden: int = 0          # critic width (0: the same as hidden)
    lr_decay_episodes: float = 0.0  # step sizes alpha / (1 + n / tau) after n episodes (0: constant)
    cut_lr: int = -1                # the authors' stop-learning rule (stop_rule.py); -1 = never stop
    goal: float = 200.0             # ... its goal (cut_lr = 1) and the return range it measures plateaus in
    return_range: float = 200.0
    weight_form: str = "alg1"
    selection_window: int = 100
    moving_average: int = 100
    test_policy: str = "sample"
    checkpoint_every: int = 100
    bb_lengths: List[float] = field(default_factory=list)
    extreme_lengths: List[float] = field(default_factory=list)
    threshold: float = 0.0
    # a registered algorithm's own parameters (its extra_parameters, e.g. entropy_coef), from the
    # preset group's "parameters"
    algorithm_parameters: Dict[str, Any] = field(default_factory=dict)
    # selection agents per (lr, beta), trained only (0: choose the lr on the measuring agents);
    # 0 is also what a spec.json written before this field existed means
    selection_seeds: int = 0
    # beta (as str(float(beta))) -> its training episodes, where it differs from train_episodes
    train_episodes_by_beta: Dict[str, int] = field(default_factory=dict)
    # the physical parameter the test values (test_lengths, nominal_length, bb_lengths,
    # extreme_lengths: the names from when only the pole length was swept) are values of: one of
    # the kind's rsrl_common.env_spec parameters. "pole_length" (CartPole/Acrobot, and every
    # spec.json written before this field existed) keeps the vector_env path and its conventions.
    sweep_parameter: str = "pole_length"
    # other physical parameters held at a value of their own (not the kind's nominal) in training
    # and testing: a group tested with agents trained for another sweep (rsrl sweep --agents-from)
    # holds the parameter they were trained at, e.g. {"pole_mass": 5.0} while gravity is swept
    held_parameters: Dict[str, float] = field(default_factory=dict)

    @property
    def name(self) -> str:
        return f"{self.env.lower()}_{self.algorithm}"

    @property
    def continuous(self) -> bool:
        """A continuous-action kind (Pendulum, the MuJoCo tasks): Gaussian policy, env_kinds.make_env."""
        from rsrl_common.env_spec import ALL_ENV_SPECS

        return ALL_ENV_SPECS[self.env].continuous_actions if self.env in ALL_ENV_SPECS else False

    @property
    def test_values(self) -> List[float]:
        """The values of sweep_parameter the agents are tested at (= test_lengths)."""
        return self.test_lengths

    @property
    def nominal_value(self) -> float:
        return self.nominal_length

    @property
    def parameter_unit(self) -> str:
        """The swept parameter's SI unit, from the kind's parameter descriptor ("" if dimensionless)."""
        from rsrl_common.env_spec import ALL_ENV_SPECS

        try:
            return ALL_ENV_SPECS[self.env].parameter(self.sweep_parameter).unit
        except KeyError:
            return "m" if self.sweep_parameter == "pole_length" else ""

    @property
    def parameter_symbol(self) -> str:
        """How reports name a value: "l" for the pole length (as before), else the parameter's name."""
        return "l" if self.sweep_parameter == "pole_length" else self.sweep_parameter

    def parameter_label(self) -> str:
        """An axis label: "pole length l [m]", "link 1 length l [m]" (Acrobot), "pole_mass [kg]"."""
        unit = f" [{self.parameter_unit}]" if self.parameter_unit else ""
        if self.sweep_parameter == "pole_length":
            return f"{self.length_name} l{unit}"
        return f"{self.sweep_parameter}{unit}"

    @property
    def length_name(self) -> str:
        """What `pole_length` is on this env: Acrobot's is the length of its first link."""
        return "link 1 length" if self.env == "Acrobot" else "pole length"

    def value_text(self, value: float) -> str:
        """ "l = 0.5" for a length (as before), else "pole_mass = 5 kg"."""
        if self.sweep_parameter == "pole_length":
            return f"l = {value:g}"
        unit = f" {self.parameter_unit}" if self.parameter_unit else ""
        return f"{self.sweep_parameter} = {value:g}{unit}"

    def agents(self) -> List[Dict[str, Any]]:
        """The measuring agents' configurations (agent 0 .. K-1); order: lr (outer), beta, seed index (inner)."""
        rows: List[Dict[str, Any]] = []
        for lr in self.lrs:
            for beta in self.betas:
                for j in range(self.seeds):
                    rows.append({"agent": len(rows), "algorithm": self.algorithm, "beta": float(beta),
                                 "lr": float(lr), "seed_index": j, "seed": derive_seed(self.base_seed, j),
                                 "role": "measure"})
        return rows

    def selection_agents(self) -> List[Dict[str, Any]]:
        """The selection agents (agent K .. K_train-1): same order, seed index j < selection_seeds."""
        rows: List[Dict[str, Any]] = []
        for lr in self.lrs:
            for beta in self.betas:
                for j in range(self.selection_seeds):
                    rows.append({"agent": self.K + len(rows), "algorithm": self.algorithm, "beta": float(beta),
                                 "lr": float(lr), "seed_index": j,
                                 "seed": derive_seed(self.base_seed, SELECTION_SEED_OFFSET + j),
                                 "role": "selection"})
        return rows

    def training_agents(self) -> List[Dict[str, Any]]:
        """Every agent of the training batch: the measuring agents, then the selection agents."""
        return self.agents() + self.selection_agents()

    @property
    def K(self) -> int:
        """Measuring agents (trained and tested)."""
        return len(self.lrs) * len(self.betas) * self.seeds

    @property
    def K_train(self) -> int:
        """Agents of the training batch: measuring + selection."""
        return len(self.lrs) * len(self.betas) * (self.seeds + self.selection_seeds)

    def episodes_for(self, beta: float) -> int:
        """The training budget of beta's agents."""
        for key, n in self.train_episodes_by_beta.items():
            if float(key) == float(beta):
                return int(n)
        return int(self.train_episodes)

    @property
    def max_train_episodes(self) -> int:
        return max([self.train_episodes] + [self.episodes_for(b) for b in self.betas])

    def budgets(self) -> np.ndarray:
        """[K_train] each training agent's episodes."""
        return np.array([self.episodes_for(r["beta"]) for r in self.training_agents()], dtype=np.int64)

    def to_dict(self) -> Dict[str, Any]:
        return asdict(self)


def variants_of(algorithm: str) -> Tuple[str, ...]:
    """The variants make_agents accepts for `algorithm` (parameters_of lists "variant"); () if none.
    An algorithm that takes a variant without a `variants` table: any name (make_agents decides)."""
    from rsrl_agent_node.algorithms import algorithm_class, parameters_of

    if "variant" not in parameters_of(algorithm):
        return ()
    variants = getattr(algorithm_class(algorithm), "variants", None)
    return tuple(variants) if variants else ("*",)


def _budgets_by_beta(group: Dict[str, Any], betas: Sequence[float]) -> Dict[str, int]:
    """The group's train_episodes_by_beta for the betas it runs (keys str(float(beta)))."""
    out = {}
    for key, n in dict(group.get("train_episodes_by_beta", {})).items():
        try:
            beta = float(key)
        except ValueError as e:
            raise ValueError(f"train_episodes_by_beta: {key!r} is not a beta") from e
        if beta in betas:   # a beta this run leaves out (--betas) has no budget to set
            out[str(beta)] = int(n)
    return out


def group_specs(preset: Dict[str, Any], envs: Optional[Sequence[str]] = None,
                algorithms: Optional[Sequence[str]] = None) -> List[GroupSpec]:
    """The groups of a preset (optionally only some envs / algorithms), validated.

    The stop-learning rule (preset stop_learning_rule) applies to the algorithms the preset's
    stop_rule_algorithms names (absent: every group); a group's variant (its own "variant", else
    the preset's) is passed to every algorithm that takes one (variants_of) and must be one it has."""
    from rsrl_agent_node.algorithms import canonical_algorithm

    envs = list(envs or preset.get("default_envs") or preset["envs"])
    stop_algorithms = preset.get("stop_rule_algorithms")
    specs = []
    for env in envs:
        if env not in preset["envs"]:
            raise ValueError(f"environment {env!r} is not in the preset (has {sorted(preset['envs'])})")
        e = preset["envs"][env]
        wanted = [canonical_algorithm(a) for a in algorithms] if algorithms else list(e["groups"])
        for alg in wanted:
            if alg not in e["groups"]:
                raise ValueError(f"algorithm {alg!r} is not in the preset for {env} (has {sorted(e['groups'])})")
            g = e["groups"][alg]
            variant = str(g.get("variant", preset.get("variant", "paper")))
            if not variants_of(alg) and "variant" not in g:
                variant = "paper"   # a preset-wide variant, for an algorithm that has none
            betas = [float(b) for b in g["betas"]]
            test_values = e.get("test_values", e.get("test_lengths"))
            nominal = e.get("nominal_value", e.get("nominal_length"))
            stop_rule = bool(preset.get("stop_learning_rule")) and (stop_algorithms is None or alg in stop_algorithms)
            spec = GroupSpec(
                env=env, algorithm=alg, hidden=int(g.get("hidden", e["hidden"])),
                betas=betas, lrs=[float(x) for x in g["lrs"]],
                seeds=int(preset["seeds"]), base_seed=int(preset["base_seed"]),
                train_episodes=int(e.get("train_episodes", preset["train_episodes"])),
                test_episodes=int(preset["test_episodes"]),
                test_lengths=[float(x) for x in test_values], nominal_length=float(nominal),
                max_episode_steps=int(e.get("max_episode_steps", preset["max_episode_steps"])),
                length_convention=str(preset["length_convention"]), gamma=float(e.get("gamma", preset["gamma"])),
                critic_lr_ratio=float(g.get("critic_lr_ratio", preset["critic_lr_ratio"])),
                variant=variant,
                critic_hidden=int(g.get("critic_hidden", 0)),
                lr_decay_episodes=float(g.get("lr_decay_episodes", preset.get("lr_decay_episodes", 0.0))),
                cut_lr=int(e.get("cut_lr", -1) if stop_rule else -1),
                goal=float(e.get("goal", 0.0)),
                return_range=float(e.get("max_episode_steps", preset["max_episode_steps"])),
                weight_form=str(preset.get("weight_form", "alg1")),
                selection_window=int(preset["selection_window"]), moving_average=int(preset["moving_average"]),
                test_policy=str(preset["test_policy"]), checkpoint_every=int(preset["checkpoint_every"]),
                bb_lengths=[float(x) for x in e.get("bb_values", e.get("bb_lengths", []))],
                extreme_lengths=[float(x) for x in e.get("extreme_values", e.get("extreme_lengths", []))],
                threshold=float(e.get("threshold", 0.0)),
                algorithm_parameters=dict(g.get("parameters", {})),
                selection_seeds=int(preset.get("selection_seeds", 0)),
                train_episodes_by_beta=_budgets_by_beta(g, betas),
                sweep_parameter=str(e.get("sweep_parameter", "pole_length")))
            validate(spec)
            specs.append(spec)
    return specs


def validate(spec: GroupSpec) -> None:
    from rsrl_env_node.vector_env import LENGTH_CONVENTIONS, check_pole_length

    problems = []
    if spec.seeds < 1 or spec.train_episodes < 1 or spec.test_episodes < 1:
        problems.append("seeds, train_episodes and test_episodes must be >= 1")
    if spec.seeds > SELECTION_SEED_OFFSET:
        problems.append(f"seeds must be <= {SELECTION_SEED_OFFSET} (the selection agents' seeds start there)")
    if spec.selection_seeds < 0:
        problems.append(f"selection_seeds must be >= 0, got {spec.selection_seeds}")
    if any(int(n) < 1 for n in spec.train_episodes_by_beta.values()):
        problems.append(f"train_episodes_by_beta must be >= 1 episodes, got {spec.train_episodes_by_beta}")
    if spec.test_episodes > (1 << 20):
        problems.append("test_episodes must be <= 2^20")
    if not spec.betas or not spec.lrs:
        problems.append("betas and lrs must not be empty")
    if any(lr <= 0 or not math.isfinite(lr) for lr in spec.lrs):
        problems.append(f"learning rates must be positive, got {spec.lrs}")
    if spec.length_convention not in LENGTH_CONVENTIONS:
        problems.append(f"length_convention must be one of {LENGTH_CONVENTIONS}")
    variants = variants_of(spec.algorithm)
    if "*" not in variants and spec.variant not in (variants or ("paper",)):
        problems.append(f"variant {spec.variant!r}: {spec.algorithm} " +
                        (f"has the variants {', '.join(variants)}" if variants
                         else "takes no variant in this algorithm core (only 'paper', its one update)"))
    else:
        # a weight form chosen for an algorithm whose paper update takes one, but whose chosen
        # variant has its own weight (the authors' REINFORCE): it would do nothing, so refuse it
        from rsrl_agent_node.algorithms import parameters_of

        if (spec.weight_form != "alg1" and "weight_form" in parameters_of(spec.algorithm)
                and "weight_form" not in parameters_of(spec.algorithm, spec.variant)):
            problems.append(f"weight_form {spec.weight_form!r} does nothing for {spec.algorithm} variant "
                            f"{spec.variant!r} (it has its own weight); leave --weight-form out")
    if spec.cut_lr not in (-1, 0, 1):
        problems.append(f"cut_lr must be -1, 0 or 1, got {spec.cut_lr}")
    if spec.test_policy not in ("sample", "greedy"):
        problems.append("test_policy must be 'sample' or 'greedy'")
    if spec.max_episode_steps < 1:
        problems.append("max_episode_steps must be >= 1")
    from rsrl_common.env_spec import ALL_ENV_SPECS

    if spec.env not in ALL_ENV_SPECS:
        problems.append(f"unknown environment kind {spec.env!r}")
    elif spec.sweep_parameter == "pole_length" and not spec.continuous:
        for length in [spec.nominal_length, *spec.test_lengths]:
            reason = check_pole_length(spec.env, length)
            if reason:
                problems.append(reason)
    else:
        if not spec.continuous:
            problems.append(f"{spec.env}: only the pole length is swept for the discrete kinds "
                            f"(sweep_parameter {spec.sweep_parameter!r})")
        for value in [spec.nominal_length, *spec.test_lengths]:
            reason = ALL_ENV_SPECS[spec.env].check_parameter(spec.sweep_parameter, value)
            if reason:
                problems.append(reason)
                break
        if spec.cut_lr != -1:
            problems.append("the authors' stop-learning rule (cut_lr) applies to CartPole/Acrobot only")
        for name, value in spec.held_parameters.items():
            if name == spec.sweep_parameter:
                problems.append(f"held parameter {name} is the swept one")
                continue
            reason = ALL_ENV_SPECS[spec.env].check_parameter(name, value) if spec.continuous else None
            if reason:
                problems.append(reason)
    if spec.held_parameters and not spec.continuous:
        problems.append(f"{spec.env}: held_parameters apply to the continuous kinds only")
    if spec.nominal_length not in spec.test_lengths:
        what = "length" if spec.sweep_parameter == "pole_length" else f"value of {spec.sweep_parameter}"
        problems.append(f"the nominal {what} {spec.nominal_length} must be one of the test {what.split()[0]}s")
    for name, values in (("bb", spec.bb_lengths), ("extreme", spec.extreme_lengths)):
        if spec.sweep_parameter != "pole_length" and any(v not in spec.test_lengths for v in values):
            problems.append(f"the {name} values {values} must be test values {spec.test_lengths}")
    if problems:
        raise ValueError(f"group {spec.name}: " + "; ".join(problems))


def make_agents_for(spec: GroupSpec):
    from rsrl_agent_node.algorithms import make_agents, parameters_of
    from rsrl_common.env_spec import ALL_ENV_SPECS
    from rsrl_env_node.vector_env import make_vector_env

    rows = spec.training_agents()
    if spec.continuous:   # a Gaussian policy over the kind's action bounds
        kind = ALL_ENV_SPECS[spec.env]
        obs_size, num_actions = kind.observation_size, 0
        low, high = kind.action_low, kind.action_high
    else:
        probe = make_vector_env(spec.env, 1)
        obs_size, num_actions, low, high = probe.observation_size, probe.num_actions, None, None
    lr = [r["lr"] for r in rows]
    # the preset's settings that this algorithm uses (weight_form, critic_*, variant are preset-wide)
    options = {"lr_critic": [spec.critic_lr_ratio * x for x in lr], "critic_hidden": spec.critic_hidden or None,
               "weight_form": spec.weight_form, "variant": spec.variant,
               "reward_sign": 1.0 if spec.env in ("CartPole", "InvertedPendulum", "InvertedDoublePendulum", "Hopper")
               else -1.0, **spec.algorithm_parameters}
    uses = parameters_of(spec.algorithm, spec.variant)
    return make_agents(spec.algorithm, obs_size, num_actions, spec.hidden, action_low=low, action_high=high,
                       beta=[r["beta"] for r in rows], gamma=spec.gamma, lr_actor=lr, seed=[r["seed"] for r in rows],
                       lr_decay_episodes=spec.lr_decay_episodes,
                       **{k: v for k, v in options.items() if k in uses or k in spec.algorithm_parameters})


def make_train_env(spec: GroupSpec, seeds: Sequence[int]):
    """One VectorEnv with env k on the reset stream of seed TRAIN_ENV_OFFSET + seeds[k].

    Continuous kinds: env_kinds.make_env (Pendulum's numpy physics, one gymnasium MuJoCo env per
    agent) with sweep_parameter at its nominal value; the same seeding (gymnasium's streams)."""
    from rsrl_env_node.vector_env import make_vector_env

    if spec.continuous:
        env = make_parameter_env(spec, len(seeds), spec.nominal_length)
    else:
        env = make_vector_env(spec.env, len(seeds), spec.max_episode_steps, spec.nominal_length,
                              spec.length_convention)
    obs = None
    for k, s in enumerate(seeds):  # reset(seed=x) seeds env i with x + i: aim env k at its own seed
        mask = np.zeros(len(seeds), dtype=bool)
        mask[k] = True
        obs = env.reset(seed=TRAIN_ENV_OFFSET + int(s) - k, mask=mask)
    return env, obs


def make_parameter_env(spec: GroupSpec, num_envs: int, value: float):
    """num_envs environments of a continuous kind (env_kinds.make_env) with spec.sweep_parameter = value."""
    from rsrl_env_node.env_kinds import make_env

    parameters = {**{k: float(v) for k, v in spec.held_parameters.items()}, spec.sweep_parameter: float(value)}
    return make_env(spec.env, num_envs, spec.max_episode_steps, parameters=parameters)
