"""`rsrl sweep`: the paper's protocol in-process, batched over agents (seeds x betas x lrs).

    rsrl sweep --preset paper --env CartPole --algorithm r_reinforce      # one group, full protocol
    rsrl sweep --quick                                                    # same pipeline, ~2 min
    rsrl sweep --preset paper --max-episode-steps 500 --length-convention consistent
    rsrl sweep --config my_sweep.json --out runs/mine                     # JSON merged over the preset
    rsrl sweep --quick --ray                                              # the same, sharded on a local Ray

Each (env, algorithm) group is one batch of the algorithm core (see engine.py). Output in
--out (default runs/sweep-<preset>-<timestamp>): per group a folder with its checkpoints and raw
returns, and at the top table.csv (one row per agent x test length), curves.npz (training returns
per agent per episode), figures/*.png (tt, ll, bb per group) and report.md (per-claim findings).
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
    from .presets import PRESETS

    parser.add_argument("--preset", choices=sorted(PRESETS),
                        help="protocol preset (default paper; without --preset, --quick, --config or --yes the "
                             "sweep only prints its plan and an estimate of its time)")
    parser.add_argument("--yes", action="store_true", help="start the sweep without naming a preset")
    parser.add_argument("--quick", action="store_true", help="shorthand for --preset quick (about 2 minutes)")
    parser.add_argument("--config", help="JSON file merged over the preset (same keys as presets.PRESETS)")
    parser.add_argument("--env", nargs="+", choices=["CartPole", "Acrobot"], help="environments (default: the preset's)")
    parser.add_argument("--algorithm", nargs="+", help="algorithms (default: every group of the preset)")
    parser.add_argument("--seeds", type=int, help="number of seeds")
    parser.add_argument("--base-seed", type=int, help="agent seed = base seed + seed index")
    parser.add_argument("--train-episodes", type=int)
    parser.add_argument("--test-episodes", type=int, help="test episodes per agent per pole length")
    parser.add_argument("--betas", type=float, nargs="+", help="override the betas of every selected group")
    parser.add_argument("--lrs", type=float, nargs="+", help="override the learning rates of every selected group")
    parser.add_argument("--max-episode-steps", type=int, help="episode cap (paper 200; gymnasium v1 500)")
    parser.add_argument("--length-convention", choices=["paper", "consistent"])
    parser.add_argument("--weight-form", choices=["alg1", "centred"],
                        help="r_reinforce's weight: alg1 = (1/beta) e^{beta R} (the paper's, default), "
                             "centred = (e^{beta R} - 1)/beta")
    parser.add_argument("--variant", choices=["paper", "authors"],
                        help="r_ac's update: paper = Alg. 2 as derived here, authors = their released code")
    parser.add_argument("--stop-rule", choices=["on", "off"],
                        help="the authors' stop-learning rule (default: on in preset authors, off otherwise)")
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
    parser.add_argument("--report-only", action="store_true", help="only rebuild table/figures/report of a finished --out")
    parser.add_argument("--compare", metavar="DIR",
                        help="with --report-only: compare the verdicts with another finished run of the same "
                             "groups (e.g. another --base-seed) and write <out>/verdict_check.md")


def build_preset(args):
    from .presets import load_preset

    name = "quick" if args.quick else (args.preset or "paper")
    preset = load_preset(name, args.config)
    for key in ("seeds", "base_seed", "train_episodes", "test_episodes", "max_episode_steps",
                "length_convention", "weight_form", "test_policy", "checkpoint_every"):
        value = getattr(args, key)
        if value is not None:
            preset[key] = value
    if getattr(args, "variant", None):
        preset["variant"] = args.variant
    if getattr(args, "stop_rule", None):
        preset["stop_learning_rule"] = args.stop_rule == "on"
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


# Measured on the 2-core machines (paper preset, CartPole, 150-280 agents per batch): training runs
# ~130,000 agent-steps/s for R-REINFORCE (an update per episode), testing ~1,500,000; training
# episodes fill ~75 % of the cap. R-AC (an update every step, a 64-unit critic) ran 35,945
# agent-steps/s with 100 agents beside a second sweep (results/cartpole_r_ac: 17.3 min, this
# estimate 12 min) and its agents reach the cap by episode ~500. An Acrobot step costs about 3x a
# CartPole one. Fewer agents per batch, or other jobs on the machine, make a sweep slower.
TRAIN_AGENT_STEPS_PER_S = {"r_reinforce": 130_000, "reinforce_baseline": 110_000, "r_ac": 45_000}
TRAIN_FILL = {"r_reinforce": 0.75, "reinforce_baseline": 0.75, "r_ac": 0.75}
TEST_AGENT_STEPS_PER_S, TEST_FILL = 1_500_000, 0.8


def estimate_seconds(spec) -> float:
    """A rough wall-time estimate of one group from the measured throughputs above."""
    cost = 1.0 if spec.env == "CartPole" else 3.0
    steps = spec.max_episode_steps * cost
    train = spec.K * spec.train_episodes * steps * TRAIN_FILL.get(spec.algorithm, 0.75) / TRAIN_AGENT_STEPS_PER_S.get(spec.algorithm, 45_000)
    test = spec.K * len(spec.test_lengths) * spec.test_episodes * steps * TEST_FILL / TEST_AGENT_STEPS_PER_S
    return train + test


def _fmt_minutes(seconds: float) -> str:
    return f"{seconds / 60:.0f} min" if seconds >= 90 else f"{seconds:.0f} s"


def analyse(groups, out: Path, command: str, wall_seconds, preset_name: str) -> Path:
    """table.csv, curves.npz, figures/*.png, report.md for finished groups."""
    from . import claims, figures

    rows = [r for g in groups for r in claims.tidy_rows(g)]
    claims.write_table(rows, out / "table.csv")
    claims.write_curves(groups, out / "curves.npz")
    figs = {}
    for g in groups:
        figs[g["spec"].name] = [str(p.relative_to(out)) for p in figures.plot_group(g, out / "figures", out.name)]
    text = claims.report_markdown(groups, command, wall_seconds, figs, preset_name)
    (out / "report.md").write_text(text)
    return out / "report.md"


def main(args) -> int:
    import torch

    from . import claims
    from .engine import Interrupted, SweepProgress, atomic_write_json, group_specs, run_group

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
    timing = json.loads(timing_path.read_text()) if timing_path.is_file() else {"wall_seconds": 0.0, "invocations": 0}

    if args.report_only:
        groups = [claims.load_group(out / s.name) for s in specs]
        print(analyse(groups, out, timing.get("command", command), timing.get("wall_seconds"), name))
        if args.compare:
            from .compare import check_markdown

            other = Path(args.compare)
            check = [claims.load_group(other / s.name) for s in specs]
            (out / "verdict_check.md").write_text(check_markdown(groups, check, out.name, other.name))
            print(out / "verdict_check.md")
        return 0

    total = sum(s.K for s in specs)
    print(f"rsrl sweep: preset {name}, {len(specs)} group(s), {total} agents -> {out}", file=sys.stderr)
    for s in specs:
        print(f"  {s.name}: {s.K} agents = {len(s.lrs)} lrs x {len(s.betas)} betas x {s.seeds} seeds; "
              f"{s.train_episodes} train episodes, {s.test_episodes} test episodes x {len(s.test_lengths)} "
              f"lengths, cap {s.max_episode_steps}, convention {s.length_convention}, "
              f"roughly {_fmt_minutes(estimate_seconds(s))}", file=sys.stderr)
    if not (args.yes or args.preset or args.quick or args.config):
        print(f"rsrl sweep: this plan takes roughly {_fmt_minutes(sum(estimate_seconds(s) for s in specs))} "
              "on 2 cores; start it with --yes, or name a preset (--preset paper, --quick for a small one)",
              file=sys.stderr)
        if not any(out.iterdir()):
            out.rmdir()
        return 2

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
                                             "train_agent_steps": g["train_agent_steps"], "agents": g["spec"].K}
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
                groups.append(run_group(s, out / s.name, progress, stop=lambda: stop["requested"], curves=tensorboard))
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
