"""`rsrl sweep`: the paper's protocol in-process, batched over agents (seeds x betas x lrs).

    rsrl sweep --preset paper --env CartPole --algorithm r_reinforce      # one group, full protocol
    rsrl sweep --quick                                                    # same pipeline, ~2 min
    rsrl sweep --preset paper --max-episode-steps 500 --length-convention consistent
    rsrl sweep --config my_sweep.json --out runs/mine                     # JSON merged over the preset
    rsrl sweep --quick --ray                                              # the same, sharded on a local Ray

Each (env, algorithm) group is one batch of the algorithm core (see engine.py). Output in
--out (default runs/sweep-<preset>-<timestamp>): per group a folder with its checkpoints and raw
returns, and at the top table.csv (one row per agent x test length), curves.npz (training returns
per agent per episode), specs.json and test_returns.npz (what `--report-only` needs to redo every
statistic from a committed folder, see run_data.py), figures/*.png (tt, ll, ll_authors, bb, cc per
group) and report.md (per-claim findings).
Interrupt with Ctrl-C: the state is checkpointed; the same command with the same --out resumes.
"""
from __future__ import annotations

import json
import shlex
import signal
import sys
import time
from pathlib import Path


def add_arguments(parser) -> None:
    from rsrl_agent_node.algorithms.weights import WEIGHT_FORMS

    from .presets import PRESETS

    parser.add_argument("--preset", choices=sorted(PRESETS),
                        help="protocol preset (default paper; without --preset, --quick, --config or --yes the "
                             "sweep only prints its plan and an estimate of its time)")
    parser.add_argument("--yes", action="store_true", help="start the sweep without naming a preset")
    parser.add_argument("--plan", action="store_true",
                        help="print the plan and an estimate of its time, start nothing (with any preset)")
    parser.add_argument("--quick", action="store_true", help="shorthand for --preset quick (about 2 minutes)")
    parser.add_argument("--config", help="JSON file merged over the preset (same keys as presets.PRESETS)")
    parser.add_argument("--env", nargs="+",
                        choices=["CartPole", "Acrobot", "Pendulum", "InvertedPendulum", "InvertedDoublePendulum",
                                 "Hopper"],
                        help="environments (default: the preset's; the continuous kinds are in preset continuous)")
    parser.add_argument("--sweep-parameter", metavar="NAME",
                        help="the physical parameter every selected env is tested over (a name of the kind's "
                             "rsrl_common.env_spec parameters, e.g. pole_mass, gravity, m, g; CartPole/Acrobot: "
                             "pole_length only); give --test-values (and --nominal-value) with it")
    parser.add_argument("--test-values", type=float, nargs="+", metavar="V",
                        help="the values of the swept parameter the frozen policies are tested at")
    parser.add_argument("--nominal-value", type=float, metavar="V",
                        help="the swept parameter's training value (default: the kind's nominal if it is a test "
                             "value, else the preset's)")
    parser.add_argument("--algorithm", nargs="+", help="algorithms (default: every group of the preset)")
    parser.add_argument("--seeds", type=int, help="number of seeds")
    parser.add_argument("--base-seed", type=int, help="agent seed = base seed + seed index")
    parser.add_argument("--train-episodes", type=int,
                        help="training episodes of every beta (replaces the preset's per-beta budgets, "
                             "train_episodes_by_beta: e.g. the paper's 5,000 for CartPole R-AC at beta 0)")
    parser.add_argument("--selection-seeds", type=int, metavar="N",
                        help="selection agents per (lr, beta): trained in the same batch, never tested, seeds "
                             "disjoint from the measuring ones; each beta's lr is chosen on them (default: the "
                             "preset's, 10 in paper/authors, 2 in quick; 0: choose on the measuring seeds)")
    parser.add_argument("--test-episodes", type=int, help="test episodes per agent per pole length")
    parser.add_argument("--betas", type=float, nargs="+", help="override the betas of every selected group")
    parser.add_argument("--lrs", type=float, nargs="+", help="override the learning rates of every selected group")
    parser.add_argument("--max-episode-steps", type=int, help="episode cap (paper 200; gymnasium v1 500)")
    parser.add_argument("--length-convention", choices=["paper", "consistent"])
    parser.add_argument("--weight-form", choices=list(WEIGHT_FORMS),
                        help="r_reinforce's weight (rsrl_agent_node.algorithms.weights): alg1 = (1/beta) e^{beta R} "
                             "(the paper's, default), centred = (e^{beta R} - 1)/beta")
    parser.add_argument("--variant", choices=["paper", "authors"],
                        help="every group's update, for the algorithms that have variants: paper = as derived "
                             "here (Alg. 1 / Alg. 2), authors = their released code")
    parser.add_argument("--stop-rule", choices=["on", "off"],
                        help="the authors' stop-learning rule, on the groups the preset names (default: on in "
                             "preset authors, for R-AC only as in their code; off otherwise)")
    parser.add_argument("--critic-lr-ratio", type=float, help="lr_critic = ratio x lr_actor for every group")
    parser.add_argument("--critic-hidden", type=int,
                        help="critic width for every group with a critic (0: as wide as the actor)")
    parser.add_argument("--lr-decay-episodes", type=float,
                        help="step sizes alpha / (1 + n / TAU) after n training episodes, every group (0: constant)")
    parser.add_argument("--test-policy", choices=["sample", "greedy"])
    parser.add_argument("--threshold", type=float, help="claim 3 return threshold (default per env in the preset)")
    parser.add_argument("--checkpoint-every", type=int, help="training checkpoint period in episodes per agent")
    parser.add_argument("--out", help="output directory (default runs/sweep-<preset>-<timestamp>); reuse it to resume")
    parser.add_argument("--progress-period", type=float, default=10.0, help="seconds between progress lines")
    parser.add_argument("--ray", nargs="?", const="", metavar="ADDRESS",
                        help="run the groups as shards (chunks of seeds) on a Ray cluster: ADDRESS is its head "
                             "(HOST:6379); without ADDRESS a local Ray instance on 127.0.0.1. Same results, bit for bit")
    parser.add_argument("--shard-seeds", type=int, metavar="N",
                        help="with --ray: seed indices per shard (default: about one shard per CPU of the cluster)")
    parser.add_argument("--tensorboard", metavar="DIR",
                        help="write TensorBoard curves of the training to DIR, one run per agent "
                             "(<env>/<algorithm>_beta.._lr.._seed..): return, length and the update metrics; "
                             "view them with `tensorboard --logdir DIR` (docs/training_metrics.md)")
    parser.add_argument("--tensorboard-every", type=int, default=10, metavar="N",
                        help="with --tensorboard: one point per agent every N training episodes (their means)")
    parser.add_argument("--agents-from", metavar="DIR",
                        help="test the agents a finished sweep trained in DIR (its --out) instead of training "
                             "them: the same command but for the test settings (--sweep-parameter, --test-values, "
                             "--test-episodes, --test-policy), e.g. one mass sweep's agents tested over gravity. "
                             "The parameter they were trained at is held at its training value")
    parser.add_argument("--report-only", action="store_true", help="only rebuild table/figures/report of a finished --out")
    parser.add_argument("--compare", metavar="DIR", nargs="+",
                        help="with --report-only: compare the verdicts with other finished runs of the same "
                             "groups (e.g. another --base-seed, the previous committed folder) and write "
                             "<out>/verdict_check.md, one section per run")


def build_preset(args):
    from .presets import load_preset

    name = "quick" if args.quick else (args.preset or "paper")
    preset = load_preset(name, args.config)
    for key in ("seeds", "base_seed", "train_episodes", "test_episodes", "max_episode_steps",
                "length_convention", "weight_form", "test_policy", "checkpoint_every", "selection_seeds"):
        value = getattr(args, key, None)
        if value is not None:
            preset[key] = value
    if getattr(args, "variant", None):
        preset["variant"] = args.variant
        for env in preset["envs"].values():
            for g in env["groups"].values():
                g.pop("variant", None)
    if args.train_episodes is not None:
        for env in preset["envs"].values():
            env.pop("train_episodes", None)   # an env's own budget (preset continuous: Pendulum's)
            for g in env["groups"].values():
                g.pop("train_episodes_by_beta", None)
    if getattr(args, "max_episode_steps", None) is not None:
        for env in preset["envs"].values():
            env.pop("max_episode_steps", None)   # an env's own cap (preset continuous)
    if getattr(args, "stop_rule", None):
        preset["stop_learning_rule"] = args.stop_rule == "on"
    _apply_sweep_parameter(args, preset)
    for env in preset["envs"].values():
        for g in env["groups"].values():
            if getattr(args, "critic_lr_ratio", None) is not None:
                g["critic_lr_ratio"] = args.critic_lr_ratio
            if getattr(args, "critic_hidden", None) is not None:
                g["critic_hidden"] = args.critic_hidden
            if getattr(args, "lr_decay_episodes", None) is not None:
                g["lr_decay_episodes"] = args.lr_decay_episodes
        if args.threshold is not None:
            env["threshold"] = args.threshold
        for g in env["groups"].values():
            if args.betas is not None:
                g["betas"] = list(args.betas)
            if args.lrs is not None:
                g["lrs"] = list(args.lrs)
    return name, preset


def _apply_sweep_parameter(args, preset) -> None:
    """--sweep-parameter / --test-values / --nominal-value over the selected envs' settings."""
    from rsrl_common.env_spec import ALL_ENV_SPECS

    parameter = getattr(args, "sweep_parameter", None)
    values = getattr(args, "test_values", None)
    nominal = getattr(args, "nominal_value", None)
    if parameter is None and values is None and nominal is None:
        return
    envs = list(getattr(args, "env", None) or preset.get("default_envs") or preset["envs"])
    for name in envs:
        e = preset["envs"].get(name)
        if e is None:
            continue   # group_specs says so
        if parameter is not None and name in ALL_ENV_SPECS and parameter not in ALL_ENV_SPECS[name].parameter_names:
            raise ValueError(f"--sweep-parameter: {name} has no physical parameter {parameter!r}; its parameters: "
                             f"{', '.join(ALL_ENV_SPECS[name].parameter_names)}")
        if parameter is not None and parameter != e.get("sweep_parameter", "pole_length"):
            if values is None:
                raise ValueError(f"--sweep-parameter {parameter} needs --test-values")
            e["sweep_parameter"] = parameter
            for key in ("bb_lengths", "bb_values", "extreme_lengths", "extreme_values"):
                e.pop(key, None)
        if values is not None:
            e.pop("test_lengths", None)
            e["test_values"] = [float(v) for v in values]
            for key in ("bb_lengths", "bb_values", "extreme_lengths", "extreme_values"):
                e.pop(key, None)
        if nominal is not None:
            e.pop("nominal_length", None)
            e["nominal_value"] = float(nominal)
        elif values is not None:
            current = e.get("nominal_value", e.get("nominal_length"))
            if current not in e["test_values"]:
                swept = e.get("sweep_parameter", "pole_length")
                try:
                    kind_nominal = ALL_ENV_SPECS[name].parameter(swept).nominal
                except KeyError:
                    kind_nominal = None
                if kind_nominal in e["test_values"]:
                    e["nominal_value"] = kind_nominal
                    e.pop("nominal_length", None)
                else:
                    raise ValueError(f"{name}: the nominal value {current} of {swept} is not one of the test "
                                     f"values {e['test_values']}: give --nominal-value")


# Measured on the 2-core machines (paper preset, CartPole, 150-280 agents per batch): training runs
# ~130,000 agent-steps/s for R-REINFORCE (an update per episode), testing ~1,500,000; training
# episodes fill ~75 % of the cap. R-AC (an update every step, a 64-unit critic) ran 35,945
# agent-steps/s with 100 agents beside a second sweep (results/cartpole_r_ac: 17.3 min, this
# estimate 12 min) and its agents reach the cap by episode ~500. An Acrobot step costs about 3x a
# CartPole one. Fewer agents per batch, or other jobs on the machine, make a sweep slower.
TRAIN_AGENT_STEPS_PER_S = {"r_reinforce": 130_000, "reinforce_baseline": 110_000, "r_ac": 45_000}
TRAIN_FILL = {"r_reinforce": 0.75, "reinforce_baseline": 0.75, "r_ac": 0.75}
TEST_AGENT_STEPS_PER_S, TEST_FILL = 1_500_000, 0.8


def estimate_seconds(spec, step_seconds: tuple[float, float] | None = None) -> float:
    """A wall-time estimate of one group: from step_seconds (measure_step_seconds(): this
    machine, now), else from the throughputs above (big batches on a quiet machine)."""
    if step_seconds is not None:
        return calibrated_seconds(spec, *step_seconds)
    cost = {"CartPole": 1.0, "Acrobot": 3.0, "Pendulum": 2.0}.get(spec.env, 30.0)   # MuJoCo: one env per agent
    steps = spec.max_episode_steps * cost
    # every training agent (measuring + selection) over its own budget
    episodes = float(spec.budgets().sum())
    train = episodes * steps * TRAIN_FILL.get(spec.algorithm, 0.75) / TRAIN_AGENT_STEPS_PER_S.get(spec.algorithm, 45_000)
    test = spec.K * len(spec.test_lengths) * spec.test_episodes * steps * TEST_FILL / TEST_AGENT_STEPS_PER_S
    return train + test


# A batch moves all its agents one step at a time: its wall time is the number of batched steps
# times the time of one, whatever the batch size (a small batch is mostly per-step overhead, which
# the agent-steps/s above leave out: a 12-agent --quick group took 16 s where they said 6 s).
# Training lasts until the slowest agent has its episodes: TRAIN_BATCH_FILL x the cap per episode,
# fitted to the recorded runs (0.45 .. 1.0 of the cap in results/, 0.69 in a --quick run of 400
# episodes: 0.67 is within 1.5x of each; tests/test_sweep_estimate.py). A test loop at one length
# runs until its longest episode ends, usually at the cap.
TRAIN_BATCH_FILL, TEST_BATCH_FILL = 0.67, 1.0


def plan_group(spec, measure=None) -> tuple[float, bool]:
    """(estimated seconds, whether to train one batch per budget), from steps timed on this machine
    now. A group whose betas have different budgets (shards.budget_shards: CartPole OAC 5,000
    episodes) is timed both ways and runs the faster: one batch steps its finished agents until the
    longest budget ends, while a batch's step costs a fixed overhead plus a part per agent, so
    splitting pays for big batches (560 agents) and not for small ones (a --quick group)."""
    from .shards import budget_shards

    measure = measure or measure_step_seconds     # (spec) -> (train, test) seconds per batched step
    whole = estimate_seconds(spec, measure(spec))
    parts = budget_shards(spec)
    if parts is None:
        return whole, False
    split = sum(estimate_seconds(p.spec, measure(p.spec)) for p in parts)
    return (split, True) if split < whole else (whole, False)


def calibrated_seconds(spec, train_step_s: float, test_step_s: float) -> float:
    """The group's wall time from the measured seconds per batched train / test step (the step of
    the whole training batch, selection agents included; the batch runs until its longest budget)."""
    train = spec.max_train_episodes * spec.max_episode_steps * TRAIN_BATCH_FILL * train_step_s
    test = len(spec.test_lengths) * spec.max_episode_steps * TEST_BATCH_FILL * test_step_s
    return train + test


def measure_step_seconds(spec, min_seconds: float = 0.25, min_steps: int = 30) -> tuple[float, float]:
    """Seconds per batched step of the group's training loop and of its test loop, timed on this
    machine now (its batch size, env, networks and load): at least min_steps steps and
    min_seconds each, from fresh agents; nothing is kept."""
    import numpy as np
    import torch

    from rsrl_agent_node.local_loop import step as loop_step
    from rsrl_env_node.vector_env import make_vector_env

    from .engine import make_agents_for, make_train_env

    def timed(step) -> float:
        step()   # first call: lazy allocations, not part of the rate
        n, t0 = 0, time.perf_counter()
        while n < min_steps or time.perf_counter() - t0 < min_seconds:
            step()
            n += 1
        return (time.perf_counter() - t0) / n

    agents = make_agents_for(spec)   # the training batch: measuring + selection agents
    env, obs = make_train_env(spec, [r["seed"] for r in spec.training_agents()])
    state = {"obs": obs}
    rows = spec.agents()             # the test batch: the measuring agents only

    def train_step():
        state["obs"] = loop_step(agents, env, state["obs"])[0]

    K, E = len(rows), spec.test_episodes
    if spec.continuous:   # the test loop's cost: about the training step's per env (no update)
        train = timed(train_step)
        return train, train * K * E / max(1, spec.K_train)
    test_env = make_vector_env(spec.env, K * E, spec.max_episode_steps, spec.nominal_length, spec.length_convention)
    test_obs = {"obs": test_env.reset(seed=0)}
    rng = np.random.default_rng(0)
    index = torch.arange(K)

    def test_step():   # what engine.evaluation_returns does per step: the frozen actors, then the envs
        with torch.no_grad():
            x = torch.from_numpy(test_obs["obs"].astype(np.float64)).reshape(K, E, -1)
            p = torch.softmax(agents.actor(x, index).reshape(K * E, -1), dim=-1).numpy()
        actions = (rng.random((K * E, 1)) > np.cumsum(p, axis=1)[:, :-1]).sum(axis=1)
        test_obs["obs"] = test_env.step(actions)[0]

    return timed(train_step), timed(test_step)


def _fmt_minutes(seconds: float) -> str:
    return f"{seconds / 60:.0f} min" if seconds >= 90 else f"{seconds:.0f} s"


def analyse(groups, out: Path, command: str, wall_seconds, preset_name: str) -> Path:
    """table.csv, curves.npz, specs.json, test_returns.npz, figures/*.png, report.md for finished groups."""
    from . import claims, figures, run_data

    # a folder rebuilt from its command keeps the data it had: rewritten, its curves.npz would gain
    # the keys of today's runs (role, episodes) and the next --report-only would read it as one
    if not any(g.get("provenance") for g in groups):
        rows = [r for g in groups for r in claims.tidy_rows(g)]
        claims.write_table(rows, out / "table.csv")
        claims.write_curves(groups, out / "curves.npz")
        run_data.save_run(groups, out)
    figs = {}
    for g in groups:
        figs[g["spec"].name] = [str(p.relative_to(out)) for p in figures.plot_group(g, out / "figures", out.name)]
    text = claims.report_markdown(groups, command, wall_seconds, figs, preset_name)
    (out / "report.md").write_text(text)
    return out / "report.md"


# What a test may change about a group whose agents were trained elsewhere (--agents-from): every
# other setting must be the training run's, or its agents are not the ones this command describes.
TEST_ONLY_FIELDS = ("test_episodes", "test_lengths", "nominal_length", "bb_lengths", "extreme_lengths",
                    "sweep_parameter", "test_policy", "threshold", "held_parameters")


def agents_from(spec, source: Path, group_dir: Path, prepare: bool = True):
    """spec, tested with the agents trained in source/<group> (rsrl sweep --agents-from): the spec
    with the training run's swept parameter held at its training value, its group folder (group_dir)
    holding a copy of the trained agents and training returns, ready to test (prepare False: only
    the spec, nothing written). Refuses a source whose training settings differ, or that is not
    trained, with the reason."""
    import dataclasses
    import shutil

    from .engine import Checkpointer, GroupSpec, atomic_write_json, check_group_dir

    src = Path(source) / spec.name
    if not (src / "spec.json").is_file():
        raise ValueError(f"--agents-from: {src} holds no group {spec.name} (no spec.json)")
    trained = GroupSpec(**json.loads((src / "spec.json").read_text()))
    progress = Checkpointer(src).read()
    if progress is None or progress.get("phase") not in ("test", "done") or not (src / "trained.pt").is_file():
        why = ("its agents were trained in budget parts and are not kept as one file"
               if (src / "shards").is_dir() else "its training has not finished")
        raise ValueError(f"--agents-from: {src}: {why}")
    held = dict(trained.held_parameters)
    if trained.sweep_parameter != spec.sweep_parameter:
        held[trained.sweep_parameter] = float(trained.nominal_length)
    held.pop(spec.sweep_parameter, None)
    spec = dataclasses.replace(spec, held_parameters=held)
    mine, theirs = spec.to_dict(), trained.to_dict()
    differ = sorted(k for k in mine if k not in TEST_ONLY_FIELDS and json.dumps(mine[k]) != json.dumps(theirs.get(k)))
    if differ:
        raise ValueError(f"--agents-from: {src} trained other agents than this command describes: "
                         + ", ".join(f"{k} {theirs.get(k)!r} there, {mine[k]!r} here" for k in differ))
    if not prepare:
        return spec
    check_group_dir(spec, group_dir)
    if Checkpointer(group_dir).read() is None:
        for name in ("trained.pt", "train_returns.npz", "train_timing.json"):
            shutil.copy(src / name, group_dir / name)
        atomic_write_json(group_dir / "progress.json",
                          {"phase": "test", "group": spec.name, "spec": spec.to_dict(), "lengths_done": 0,
                           "agent_steps": progress.get("agent_steps", 0), "elapsed": progress.get("elapsed", 0.0),
                           "agents_from": str(src)})
    return spec


def _run_group_locally(spec, group_dir: Path, progress, stop, curves, split: bool):
    """engine.run_group, or with split (plan_group) one batch per training budget
    (shards.budget_shards: the same numbers, without stepping finished agents). A group folder
    that holds one way's unfinished training resumes that way."""
    from . import shards
    from .engine import Checkpointer, check_group_dir, run_group

    parts = shards.budget_shards(spec)
    check_group_dir(spec, group_dir)
    whole_started = Checkpointer(group_dir).read() is not None
    if parts is not None and ((group_dir / "shards").is_dir() or (group_dir / "parts").is_dir()) and not whole_started:
        split = True
    if parts is None or not split or whole_started:
        return run_group(spec, group_dir, progress, stop=stop, curves=curves)
    return shards.run_in_budget_shards(spec, group_dir, parts, progress, stop=stop, curves=curves)


def main(args) -> int:
    import torch

    from . import claims
    from .engine import Interrupted, SweepProgress, atomic_write_json, group_specs

    torch.set_num_threads(1)  # 2 shared cores: one thread per process is the fastest here anyway
    try:
        name, preset = build_preset(args)
        specs = group_specs(preset, args.env, args.algorithm)
    except ValueError as e:
        print(f"rsrl sweep: {e}", file=sys.stderr)
        return 2
    tensorboard = None
    if getattr(args, "tensorboard", None):
        if args.ray is not None or args.report_only:
            print("rsrl sweep: --tensorboard writes while training in this process; it does not combine with "
                  + ("--ray" if args.ray is not None else "--report-only"), file=sys.stderr)
            return 2
        from .tensorboard_log import SweepTensorBoard
        try:
            tensorboard = SweepTensorBoard(args.tensorboard, args.tensorboard_every)
        except ValueError as e:
            print(f"rsrl sweep: {e}", file=sys.stderr)
            return 2
    out = Path(args.out or f"runs/sweep-{name}-{time.strftime('%Y%m%d-%H%M%S')}")
    out.mkdir(parents=True, exist_ok=True)
    command = "rsrl sweep " + " ".join(shlex.quote(a) for a in sys.argv[2:]) if sys.argv[1:2] == ["sweep"] \
        else "rsrl sweep " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    timing_path = out / "timing.json"
    # a resume adds to the run's timing; a fresh run into a folder that holds another run's files
    # (a committed results folder: no per-group state) starts its own
    resuming = args.report_only or any((out / s.name).is_dir() for s in specs)
    timing = json.loads(timing_path.read_text()) if timing_path.is_file() and resuming \
        else {"wall_seconds": 0.0, "invocations": 0}

    if args.report_only:
        from . import run_data

        def load(directory: Path):
            """A run's groups: from its per-group folders, else from a results folder's top-level files."""
            if run_data.is_committed_folder(directory, specs):
                return run_data.load_run(directory, specs)
            return [claims.load_group(directory / s.name) for s in specs]

        try:
            groups = load(out)
        except (OSError, ValueError) as e:
            print(f"rsrl sweep: cannot read the run in {out}: {e}", file=sys.stderr)
            return 2
        ran = timing.get("command", command)
        print(analyse(groups, out, ran, timing.get("wall_seconds"), run_data.preset_of(ran, name)))
        if args.compare:
            from .compare import check_markdown_many

            others = []
            for other in map(Path, args.compare):
                try:
                    others.append((load(other), other.name))
                except (OSError, ValueError) as e:
                    print(f"rsrl sweep: cannot read the run in {other}: {e}", file=sys.stderr)
                    return 2
            (out / "verdict_check.md").write_text(check_markdown_many(groups, others, out.name))
            print(out / "verdict_check.md")
        return 0

    if getattr(args, "agents_from", None):
        if args.ray is not None:
            print("rsrl sweep: --agents-from tests in this process; it does not combine with --ray", file=sys.stderr)
            return 2
        try:
            specs = [agents_from(s, Path(args.agents_from), out / s.name, prepare=not args.plan) for s in specs]
        except (OSError, ValueError) as e:
            print(f"rsrl sweep: {e}", file=sys.stderr)
            return 2
        print(f"rsrl sweep: testing the agents trained in {args.agents_from} (held: "
              + "; ".join(f"{s.name} " + (", ".join(f"{k} = {v:g}" for k, v in s.held_parameters.items()) or "none")
                          for s in specs) + ")", file=sys.stderr)
    total = sum(s.K_train for s in specs)
    print(f"rsrl sweep: preset {name}, {len(specs)} group(s), {total} agents -> {out}", file=sys.stderr)
    estimates, split = {}, {}
    for s in specs:   # timed here, now: a few batched steps of each group (~1 s each)
        from .claims import budget_text

        if getattr(args, "agents_from", None):   # trained already: the test loop only
            estimates[s.name], split[s.name] = calibrated_seconds(s, 0.0, measure_step_seconds(s)[1]), False
        else:
            estimates[s.name], split[s.name] = plan_group(s)
        selection = (f" + {s.K_train - s.K} selection agents ({s.selection_seeds} seeds per lr x beta, trained only)"
                     if s.selection_seeds else "")
        print(f"  {s.name}: {s.K} agents = {len(s.lrs)} lrs x {len(s.betas)} betas x {s.seeds} seeds{selection}; "
              f"{budget_text(s)} train episodes, {s.test_episodes} test episodes x {len(s.test_lengths)} "
              + (f"lengths, cap {s.max_episode_steps}, convention {s.length_convention}, "
                 if s.sweep_parameter == "pole_length" else
                 f"values of {s.parameter_label()} {s.test_lengths}, cap {s.max_episode_steps}, ") +
              f"roughly {_fmt_minutes(estimates[s.name])}"
              + (" (one batch per training budget)" if split[s.name] else ""), file=sys.stderr)
    if args.plan or not (args.yes or args.preset or args.quick or args.config):
        how = ("run it without --plan" if args.plan else
               "start it with --yes, or name a preset (--preset paper, --quick for a small one)")
        print(f"rsrl sweep: this plan takes roughly {_fmt_minutes(sum(estimates.values()))} "
              f"on 2 cores; {how}", file=sys.stderr)
        if not any(out.iterdir()):
            out.rmdir()
        return 0 if args.plan else 2

    stop = {"requested": False}

    def on_sigint(signum, frame):
        if stop["requested"]:  # second Ctrl-C: give up at once
            raise KeyboardInterrupt
        stop["requested"] = True
        print("\nrsrl sweep: stopping after the current step and saving a checkpoint "
              "(Ctrl-C again to abort without saving)", file=sys.stderr, flush=True)

    previous = signal.signal(signal.SIGINT, on_sigint)
    t0 = time.monotonic()
    progress = SweepProgress(period=args.progress_period)
    groups = []

    def save_timing():
        timing["wall_seconds"] = timing.get("wall_seconds", 0.0) + time.monotonic() - t0
        timing["invocations"] = timing.get("invocations", 0) + 1
        timing.setdefault("command", command)
        timing["groups"] = {g["spec"].name: {"train_seconds": g["train_seconds"], "test_seconds": g["test_seconds"],
                                             "train_agent_steps": g["train_agent_steps"], "agents": g["spec"].K_train,
                                             "estimated_seconds": round(estimates[g["spec"].name], 1)}
                            for g in groups}
        atomic_write_json(timing_path, timing)

    try:
        if args.ray is not None:
            from . import ray_sweep

            sharded = ray_sweep.run(specs, out, args.ray or None, args.shard_seeds, stop=lambda: stop["requested"])
            if sharded is None:
                save_timing()
                return 130
            groups.extend(sharded)
        else:
            for s in specs:
                groups.append(_run_group_locally(s, out / s.name, progress, stop=lambda: stop["requested"],
                                                 curves=tensorboard, split=split[s.name]))
    except Interrupted as e:
        save_timing()
        print(f"rsrl sweep: {e}; state saved. Resume with the same command and --out {out}", file=sys.stderr)
        return 130
    except ValueError as e:
        print(f"rsrl sweep: {e}", file=sys.stderr)
        return 2
    finally:
        signal.signal(signal.SIGINT, previous)
        if tensorboard is not None:
            tensorboard.close()
    save_timing()
    report = analyse(groups, out, timing["command"], timing["wall_seconds"], name)
    print(f"rsrl sweep: done in {timing['wall_seconds'] / 60:.1f} min; report {report}", file=sys.stderr)
    return 0
