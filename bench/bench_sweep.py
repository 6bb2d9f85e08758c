"""Wall time of the batched paper protocol for ONE algorithm on ONE env vs the authors' sequential way.

Batched: `rsrl sweep --preset paper --env ENV --algorithm ALG` (all lrs x betas x seeds in one
batch, testing vectorised over agents x episodes). Either reuse a finished run's timing
(--from-run DIR, e.g. the results run) or run it here (--run, long: ~10-25 min on 2 cores).

Sequential estimate (the authors' loop: one agent, one env, one step at a time): time K = 1 runs
of the same core + a 1-env VectorEnv for --episodes training episodes at a few of the preset's
(beta, lr) configurations, and K = 1 frozen-policy test episodes; then extrapolate with the
batched run's own totals: train agent-steps x (seconds per K=1 training step) + test agent-steps
x (seconds per K=1 test step). Per-step cost of a K = 1 R-REINFORCE step depends a little on the
episode length (one update per episode); the estimate uses the measured average over the first
--episodes episodes, stated in the JSON.

    .venv/bin/python bench/bench_sweep.py --from-run runs/paper-cartpole-r_reinforce [--json bench/out/sweep.json]
"""
from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np
import torch

REPO = Path(__file__).resolve().parents[1]
for pkg in ("rsrl_env_node", "rsrl_agent_node", "rsrl_eval_node", "rsrl_research", "rsrl_bringup"):
    sys.path.insert(0, str(REPO / "src" / pkg))
from rsrl_agent_node.algorithms import make_agents  # noqa: E402
from rsrl_env_node.vector_env import make_vector_env  # noqa: E402
from rsrl_research import engine as sweep_runner  # noqa: E402
from rsrl_research import presets as sweep_presets


def sequential_train(spec, beta, lr, seed, episodes):
    """Seconds and agent-steps of one K = 1 training run of `episodes` episodes."""
    env = make_vector_env(spec.env, 1, spec.max_episode_steps, spec.nominal_length, spec.length_convention,
                          seed=sweep_runner.TRAIN_ENV_OFFSET + seed)
    critic = {"lr_critic": lr * spec.critic_lr_ratio} if spec.algorithm != "r_reinforce" else {}
    agent = make_agents(spec.algorithm, env.observation_size, env.num_actions, spec.hidden, beta=beta,
                        gamma=spec.gamma, lr_actor=lr, seed=seed, **critic)
    obs, done_eps, steps = env.reset(), 0, 0
    t0 = time.perf_counter()
    while done_eps < episodes:
        a = agent.act(obs)
        obs, r, term, trunc = env.step(a.numpy())
        agent.observe(r, obs, term, trunc)
        steps += 1
        if term[0] or trunc[0]:
            done_eps += 1
            obs = env.reset()
    return time.perf_counter() - t0, steps, agent


def sequential_test(spec, agent, episodes):
    """Seconds and agent-steps of `episodes` K = 1 frozen-policy episodes (act() per step)."""
    agent.train = False
    env = make_vector_env(spec.env, 1, spec.max_episode_steps, spec.test_lengths[0], spec.length_convention, seed=12345)
    steps, t0 = 0, time.perf_counter()
    for _ in range(episodes):
        obs = env.reset()
        while True:
            a = agent.act(obs)
            obs, r, term, trunc = env.step(a.numpy())
            agent.observe(r, obs, term, trunc)
            steps += 1
            if term[0] or trunc[0]:
                break
    return time.perf_counter() - t0, steps


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--env", default="CartPole")
    ap.add_argument("--algorithm", default="r_reinforce")
    ap.add_argument("--from-run", help="a finished `rsrl sweep` --out directory of this env/algorithm (paper preset)")
    ap.add_argument("--run", action="store_true", help="run the full batched preset here (long)")
    ap.add_argument("--episodes", type=int, default=300, help="K=1 training episodes per timed configuration")
    ap.add_argument("--configs", type=int, default=3, help="how many (beta, lr) configurations to time at K=1")
    ap.add_argument("--test-episodes", type=int, default=30, help="K=1 test episodes timed")
    ap.add_argument("--json", default=str(REPO / "bench" / "out" / "sweep.json"))
    args = ap.parse_args()
    torch.set_num_threads(1)

    preset = sweep_presets.load_preset("paper")
    spec, = sweep_runner.group_specs(preset, [args.env], [args.algorithm])
    run_dir = Path(args.from_run) if args.from_run else REPO / "bench" / "out" / f"run-{spec.name}"
    if args.run and not args.from_run:
        import subprocess

        t0 = time.monotonic()
        subprocess.run([sys.executable, "-m", "rsrl_bringup.cli", "sweep", "--preset", "paper", "--env", args.env,
                        "--algorithm", args.algorithm, "--out", str(run_dir), "--progress-period", "60"],
                       check=True, env={**__import__("os").environ,
                                        "PYTHONPATH": ":".join(str(REPO / "src" / p) for p in
                                                               ("rsrl_env_node", "rsrl_agent_node", "rsrl_eval_node", "rsrl_research", "rsrl_bringup"))})
        print(f"batched run took {time.monotonic() - t0:.0f} s", file=sys.stderr)
    if not (run_dir / "timing.json").exists():
        # make bench on a fresh machine: no finished run to time, and the full preset is long
        note = (f"no finished run in {run_dir}: pass --from-run DIR of an `rsrl sweep --preset paper "
                f"--env {args.env} --algorithm {args.algorithm}` run, or --run to do it here (~10-25 min)")
        print(f"bench_sweep: skipped: {note}")
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps({"benchmark": "sweep", "skipped": note, "targets": []}, indent=2))
        return 0
    timing = json.loads((run_dir / "timing.json").read_text())
    g = timing["groups"][spec.name]
    test_timing = json.loads((run_dir / spec.name / "test_timing.json").read_text())
    test_steps = test_timing.get("test_agent_steps")
    if not test_steps:  # older runs: CartPole's return is the episode length
        with np.load(run_dir / spec.name / "test_returns.npz") as z:
            test_steps = int(z["returns"].sum()) if spec.env == "CartPole" else None
    batched_wall = float(timing["wall_seconds"])

    # K = 1 timings at a spread of the preset's configurations
    rows = spec.agents()
    picks = [rows[i] for i in np.linspace(0, len(rows) - 1, args.configs).round().astype(int)]
    per_step, measured = [], []
    agent = None
    for r in picks:
        secs, steps, agent = sequential_train(spec, r["beta"], r["lr"], r["seed"], args.episodes)
        per_step.append(secs / steps)
        measured.append({"beta": r["beta"], "lr": r["lr"], "seed": r["seed"], "episodes": args.episodes,
                         "seconds": secs, "agent_steps": steps, "us_per_step": 1e6 * secs / steps})
    train_step_s = float(np.mean(per_step))
    test_secs, test_n = sequential_test(spec, agent, args.test_episodes)
    test_step_s = test_secs / test_n
    seq_train = g["train_agent_steps"] * train_step_s
    seq_test = (test_steps or 0) * test_step_s
    sequential = seq_train + seq_test
    result = {
        "benchmark": "sweep", "group": spec.name, "agents": spec.K, "preset": "paper",
        "torch": torch.__version__, "threads": torch.get_num_threads(), "python": platform.python_version(),
        "batched": {"wall_seconds": batched_wall, "train_seconds": g["train_seconds"],
                    "test_seconds": g["test_seconds"], "train_agent_steps": g["train_agent_steps"],
                    "test_agent_steps": test_steps, "run_dir": str(run_dir),
                    "train_agent_steps_per_s": g["train_agent_steps"] / g["train_seconds"]},
        "sequential_estimate": {"seconds": sequential, "train_seconds": seq_train, "test_seconds": seq_test,
                                "us_per_train_step_K1": 1e6 * train_step_s, "us_per_test_step_K1": 1e6 * test_step_s,
                                "timed_configs": measured, "timed_test_episodes": args.test_episodes},
        "speedup": sequential / batched_wall,
    }
    print(f"{spec.name}: {spec.K} agents, paper preset")
    print(f"  batched (one process, 1 thread): {batched_wall / 60:6.1f} min  "
          f"(train {g['train_seconds'] / 60:.1f} min at {result['batched']['train_agent_steps_per_s']:,.0f} agent-steps/s, "
          f"test {g['test_seconds'] / 60:.1f} min)")
    print(f"  sequential K=1 estimate:         {sequential / 60:6.1f} min  "
          f"({1e6 * train_step_s:.0f} us/train step, {1e6 * test_step_s:.0f} us/test step)")
    print(f"  ratio sequential / batched:      {result['speedup']:6.1f} x")
    out = Path(args.json)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2) + "\n")
    print(f"  -> {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
