"""`rsrl compare`: rsrl agents and Stable-Baselines3 agents on one budget, judged by one evaluator sweep.

    rsrl compare --agents r_ac:-0.001 r_ac:0 sb3:PPO sb3:A2C sb3:DQN --seeds 5 --budget 30000 \\
                 --out results/cartpole_vs_sb3

1. Train every agent for every seed on the same number of CartPole env steps (--budget), with the
   episode cap --max-episode-steps: an rsrl agent (`ALGORITHM:BETA`, e.g. r_ac:-0.001,
   r_reinforce:-0.1) in-process with the algorithm core the agent node runs (local_loop.step,
   the node's default hyperparameters), an SB3 agent (`sb3:ALGO`) through rsrl_gym, i.e. over
   ROS topics with an env node in the same process. Agent seed = env seed = seed index.
2. Evaluate every trained agent the same way: an env node (num_envs = --episodes, seed 1000 +
   seed index, the same for every agent), the agent in eval mode (rsrl: `agent_node` with the
   checkpoint; SB3: `policy_node` with the model) and the evaluator (`eval_node`) running its
   pole-length sweep over --lengths with --episodes episodes per length; the counted episodes'
   returns are read back from the evaluator's bag.
3. Write --out/table.csv and report.md (mean, CVaR_0.1, CVaR_0.9 per length per agent, returns
   pooled over seeds, 95 % seed-bootstrap CIs: seeds resampled, their episodes pooled),
   returns.csv (every counted episode), figures/comparison.png (mean return and CVaR_0.1 vs
   pole length, one line per agent, seed-bootstrap bands), timing.json (command, times).
Models, checkpoints and bags go to --work (default runs/compare-<time>); an existing model or
evaluation there is reused, so the same command resumes after an interruption.
"""
from __future__ import annotations

import csv
import json
import os
import shlex
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Dict, List, Sequence

import numpy as np

from rsrl_common import markdown

ALPHAS = (0.1, 0.9)
N_BOOT = 1000
EVAL_SEED_OFFSET = 1000   # evaluation env seed = this + seed index (training used the seed index)
# SB3 settings per algorithm (the rest are SB3's defaults): rl-baselines3-zoo's CartPole-v1
# hyperparameters for one environment, PPO's rollout shortened to 256 steps.
SB3_SETTINGS: Dict[str, Dict] = {
    "PPO": dict(n_steps=256, batch_size=64, n_epochs=10, learning_rate=1e-3, gae_lambda=0.95, gamma=0.98),
    "A2C": dict(ent_coef=0.0),
    "DQN": dict(learning_rate=2.3e-3, batch_size=64, buffer_size=100_000, learning_starts=1000, gamma=0.99,
                target_update_interval=10, train_freq=256, gradient_steps=128, exploration_fraction=0.16,
                exploration_final_eps=0.04, policy_kwargs=dict(net_arch=[256, 256])),
}


@dataclass(frozen=True)
class AgentSpec:
    kind: str          # "rsrl" or "sb3"
    algorithm: str     # r_ac / r_reinforce / reinforce_baseline, or the SB3 class name
    beta: float = 0.0

    @property
    def label(self) -> str:
        return f"sb3 {self.algorithm}" if self.kind == "sb3" else f"{self.algorithm} beta={self.beta:g}"

    @property
    def slug(self) -> str:
        return (f"sb3_{self.algorithm.lower()}" if self.kind == "sb3"
                else f"{self.algorithm}_beta{self.beta:g}".replace("-", "m").replace(".", "p"))


def parse_agent(text: str) -> AgentSpec:
    """'sb3:PPO' or 'ALGORITHM:BETA' (r_ac:-0.001); ValueError says what is accepted."""
    from rsrl_agent_node.algorithms import canonical_algorithm
    head, _, tail = text.partition(":")
    if head == "sb3":
        if tail not in SB3_SETTINGS:
            raise ValueError(f"agent {text!r}: SB3 algorithms here are {sorted(SB3_SETTINGS)}")
        return AgentSpec("sb3", tail)
    try:
        return AgentSpec("rsrl", canonical_algorithm(head), float(tail or 0.0))
    except ValueError as e:
        raise ValueError(f"agent {text!r}: expected sb3:ALGO or ALGORITHM:BETA (e.g. r_ac:-0.001): {e}") from None


def add_arguments(parser) -> None:
    parser.add_argument("--agents", nargs="+", default=["r_ac:-0.001", "r_ac:0", "sb3:PPO", "sb3:A2C", "sb3:DQN"],
                        help="rsrl agents as ALGORITHM:BETA, SB3 agents as sb3:ALGO (PPO, A2C, DQN)")
    parser.add_argument("--seeds", type=int, default=5, help="seeds per agent (seed index 0 .. n-1)")
    parser.add_argument("--budget", type=int, default=30_000, help="training env steps per agent and seed")
    parser.add_argument("--max-episode-steps", type=int, default=200, help="episode cap (paper 200)")
    parser.add_argument("--lengths", type=float, nargs="+", default=[0.3, 0.4, 0.5, 0.6, 0.7, 0.8],
                        help="the evaluator's sweep of pole lengths [m]")
    parser.add_argument("--episodes", type=int, default=20, help="evaluation episodes per length per seed")
    parser.add_argument("--deterministic", action="store_true",
                        help="evaluate with the most probable action (default: sample from the policy, as "
                             "the rsrl agent's eval mode does; DQN acts greedily either way)")
    parser.add_argument("--out", default="", help="report folder (default: the --work folder)")
    parser.add_argument("--work", default="", help="models, checkpoints, bags (default runs/compare-<time>)")


# --- training -------------------------------------------------------------------------------
def rsrl_hyperparameters(spec: AgentSpec, seed: int) -> Dict:
    """The agent node's parameters for this agent: its defaults, so its checkpoint loads there."""
    from rsrl_agent_node.algorithms.defaults import DEFAULTS
    d = DEFAULTS[spec.algorithm]
    return {"algorithm": spec.algorithm, "beta": spec.beta, "seed": seed, "lr_actor": d["lr_actor"],
            "lr_critic": d["lr_critic"], "critic_hidden": int(d["critic_hidden"])}


def train_rsrl(spec: AgentSpec, seed: int, budget: int, cap: int, path: Path) -> Dict:
    import torch

    from rsrl_agent_node.algorithms import make_agents, parameters_of, save
    from rsrl_agent_node.local_loop import step
    from rsrl_env_node.vector_env import make_vector_env
    torch.set_num_threads(1)
    h = rsrl_hyperparameters(spec, seed)
    # only the settings this algorithm has: make_agents refuses one it would ignore
    critic = ({"lr_critic": h["lr_critic"], "critic_hidden": h["critic_hidden"] or None}
              if "lr_critic" in parameters_of(spec.algorithm) else {})
    agents = make_agents(spec.algorithm, 4, 2, 16, beta=spec.beta, gamma=0.99, lr_actor=h["lr_actor"],
                         seed=seed, **critic)
    env = make_vector_env("CartPole", num_envs=1, max_episode_steps=cap, seed=seed)
    obs = env.reset()
    for _ in range(budget):
        obs, *_ = step(agents, env, obs)
    save(agents, path)
    return {"episodes": int(agents.episodes_completed[0])}


def train_sb3(spec: AgentSpec, seed: int, budget: int, cap: int, path: Path) -> Dict:
    import gymnasium as gym
    import stable_baselines3
    import torch

    import rsrl_gym  # noqa: F401  (registers rsrl/CartPole-v1)
    torch.set_num_threads(1)
    env = gym.make("rsrl/CartPole-v1", start_node=True, namespace=f"/compare_train_{spec.slug}_{seed}",
                   node_parameters={"seed": seed, "max_episode_steps": cap}, max_episode_steps=cap)
    try:
        model = getattr(stable_baselines3, spec.algorithm)("MlpPolicy", env, seed=seed, device="cpu", verbose=0,
                                                           **SB3_SETTINGS[spec.algorithm])
        model.learn(budget)
        model.save(path)
    finally:
        env.close()
    return {}


# --- evaluation -----------------------------------------------------------------------------
def _executable(package: str, name: str) -> str:
    from ament_index_python.packages import get_package_prefix
    return str(Path(get_package_prefix(package)) / "lib" / package / name)


def _ros_args(namespace: str, params: Dict) -> List[str]:
    args = ["--ros-args", "-r", f"__ns:={namespace}"]
    for key, value in params.items():
        text = ("true" if value else "false") if isinstance(value, bool) else (
            json.dumps(value) if isinstance(value, list) else str(value))
        args += ["-p", f"{key}:={text}"]
    return args


def _wait_for_the_evaluator(processes, names, log_path: Path, timeout: float = 1800.0) -> int:
    """The evaluator's exit code, once it exits; an error as soon as the env or the agent exits
    first (the sweep would wait for them until the timeout)."""
    deadline = time.monotonic() + timeout
    while (code := processes[2].poll()) is None:
        for process, name in zip(processes[:2], names):
            if process.poll() is not None:
                raise RuntimeError(f"the {name} exited (code {process.returncode}) before the evaluator's "
                                   f"sweep finished; see {log_path}")
        if time.monotonic() > deadline:
            raise RuntimeError(f"the evaluator's sweep did not finish in {timeout:.0f} s; see {log_path}")
        time.sleep(0.5)
    return code


def evaluate(spec: AgentSpec, seed: int, model: Path, args, work: Path) -> List[Dict]:
    """The evaluator's sweep of this trained agent; one dict per counted episode."""
    from rsrl_eval_node.bag_reader import read_bag
    namespace = f"/compare_eval_{spec.slug}_{seed}"
    bag_dir = work / "bags" / f"{spec.slug}_seed{seed}"
    env_params = {"seed": EVAL_SEED_OFFSET + seed, "max_episode_steps": args.max_episode_steps,
                  "num_envs": args.episodes}
    if spec.kind == "sb3":
        agent = [_executable("rsrl_agent_node", "policy_node")] + _ros_args(namespace, {
            "policy": f"sb3:{spec.algorithm}:{model}", "deterministic": bool(args.deterministic), "seed": seed,
            "label": spec.slug})
    else:
        agent = [_executable("rsrl_agent_node", "agent_node")] + _ros_args(namespace, {
            **rsrl_hyperparameters(spec, seed), "mode": "eval", "checkpoint": str(model),
            "greedy": bool(args.deterministic), "log_every": 1_000_000})
    evaluator = [_executable("rsrl_eval_node", "eval_node")] + _ros_args(namespace, {
        "bag_dir": str(bag_dir), "sweep_pole_lengths": [float(x) for x in args.lengths],
        "sweep_episodes": args.episodes, "sweep_autostart": True, "exit_when_done": True})
    log_path = work / "logs" / f"{spec.slug}_seed{seed}.log"
    log_path.parent.mkdir(parents=True, exist_ok=True)
    with open(log_path, "w") as log:
        processes = [subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
                     for command in ([_executable("rsrl_env_node", "env_node")] + _ros_args(namespace, env_params),
                                     agent, evaluator)]
        try:
            code = _wait_for_the_evaluator(processes, ("env node", spec.label, "evaluator"), log_path)
        finally:
            for process in processes[:2]:
                process.send_signal(2)
            for process in processes:
                try:
                    process.wait(20)
                except subprocess.TimeoutExpired:
                    process.kill()
    if code != 0:
        raise RuntimeError(f"{spec.label} seed {seed}: the evaluator's sweep failed (exit code {code}); see {log_path}")
    [report_path] = sorted(bag_dir.glob("*.sweep-1.json"))
    report = json.loads(report_path.read_text())
    contents = read_bag(report_path.with_name(report_path.name.replace(".sweep-1.json", ".mcap")))
    episodes = []
    for row in report["rows"]:
        for run_id, env_id, episode in row["episodes"]:
            recorded = contents.episodes[(run_id, env_id, episode)]
            episodes.append({"agent": spec.label, "seed": seed, "pole_length": row["pole_length"],
                             "run_id": run_id, "env_id": env_id, "episode": episode,
                             "return": float(recorded.summary["episode_return"])})
    return episodes


# --- report ---------------------------------------------------------------------------------
def seed_bootstrap(per_seed: Sequence[np.ndarray], statistic, seed: int = 0):
    """(estimate, low, high): statistic of the pooled returns, 95 % CI resampling seeds (their
    episodes pooled)."""
    from rsrl_eval_node.risk_metrics import percentile_bootstrap

    pooled = np.concatenate(per_seed)
    boot = percentile_bootstrap(
        lambda idx: np.array([statistic(np.concatenate([per_seed[i] for i in row])) for row in idx]),
        len(per_seed), n_boot=N_BOOT, seed=seed)
    return float(statistic(pooled)), float(boot.low), float(boot.high)


def summarise(episodes: List[Dict], agents: List[str], lengths: Sequence[float]) -> List[Dict]:
    from rsrl_eval_node.risk_metrics import cvar
    statistics = {"mean": np.mean, "cvar_0.1": lambda r: cvar(r, 0.1), "cvar_0.9": lambda r: cvar(r, 0.9)}
    rows = []
    for agent in agents:
        mine = [e for e in episodes if e["agent"] == agent]
        seeds = sorted({e["seed"] for e in mine})
        for length in lengths:
            per_seed = [np.array([e["return"] for e in mine if e["seed"] == s and e["pole_length"] == length])
                        for s in seeds]
            row = {"agent": agent, "pole_length": length, "seeds": len(seeds), "episodes": sum(map(len, per_seed))}
            for name, statistic in statistics.items():
                row[name], row[f"{name}_low"], row[f"{name}_high"] = seed_bootstrap(per_seed, statistic)
            rows.append(row)
    return rows


def plot(rows: List[Dict], agents: List[str], path: Path, title: str) -> Path:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), sharey=True)
    for ax, (metric, name) in zip(axes, [("mean", "mean return"), ("cvar_0.1", "CVaR$_{0.1}$ of the return")]):
        for agent in agents:
            mine = [r for r in rows if r["agent"] == agent]
            x = [r["pole_length"] for r in mine]
            line, = ax.plot(x, [r[metric] for r in mine], marker="o", label=agent)
            ax.fill_between(x, [r[f"{metric}_low"] for r in mine], [r[f"{metric}_high"] for r in mine],
                            color=line.get_color(), alpha=0.15)
        ax.axvline(0.5, color="grey", lw=0.8, ls=":")
        ax.set_xlabel("pole length [m] (trained at 0.5)")
        ax.set_title(name)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("return")
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=min(len(labels), 6), fontsize=8, frameon=False)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _cell(row: Dict, name: str) -> str:
    return f"{row[name]:.1f} [{row[name + '_low']:.1f}, {row[name + '_high']:.1f}]"


def write_report(out: Path, rows: List[Dict], episodes: List[Dict], agents: List[str], args, command: str,
                 timing: Dict) -> None:
    out.mkdir(parents=True, exist_ok=True)
    names = list(rows[0])
    with open(out / "table.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=names)
        writer.writeheader()
        writer.writerows(rows)
    with open(out / "returns.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(episodes[0]))
        writer.writeheader()
        writer.writerows(episodes)
    title = (f"CartPole, {args.seeds} seeds x {args.episodes} episodes per length, training budget "
             f"{args.budget} env steps, cap {args.max_episode_steps}")
    plot(rows, agents, out / "figures" / "comparison.png", title)
    lines = [f"# rsrl agents vs Stable-Baselines3 on CartPole: {args.budget} training steps, {args.seeds} seeds", "",
             f"Command: `{command}`", "",
             f"Every agent trained {args.budget} env steps per seed (cap {args.max_episode_steps}); evaluated by the "
             f"evaluator's sweep over {', '.join(f'{x:g}' for x in args.lengths)} m, {args.episodes} episodes per "
             f"length per seed ({'deterministic' if args.deterministic else 'sampled'} actions; DQN greedy), env "
             f"seed {EVAL_SEED_OFFSET} + seed index for every agent. Cells: the statistic of the returns pooled "
             f"over seeds [95 % seed-bootstrap CI, {N_BOOT} resamples of the seeds]. CVaR_a: mean of the worst "
             "a-fraction (Acerbi-Tasche).", "",
             "![comparison](figures/comparison.png)", ""]
    for metric, name in (("mean", "Mean return"), ("cvar_0.1", "CVaR_0.1"), ("cvar_0.9", "CVaR_0.9")):
        cells = []
        for agent in agents:
            mine = {r["pole_length"]: r for r in rows if r["agent"] == agent}
            cells.append([agent] + [_cell(mine[x], metric) for x in args.lengths])
        lines += [f"## {name}", ""] + markdown.table(["agent"] + [f"{x:g} m" for x in args.lengths], cells) + [""]
    lines += ["## Time", "", "Wall seconds of this invocation; models and evaluations found in --work were reused "
              "(their seeds are counted under `reused`).", ""]
    lines += markdown.table(["agent", "training s", "evaluation s", "reused (train / eval)"],
                            [[agent, f"{timing['train'][agent]:.0f}", f"{timing['eval'][agent]:.0f}",
                              f"{timing['reused'][agent][0]} / {timing['reused'][agent][1]}"] for agent in agents])
    lines.append("")
    (out / "report.md").write_text("\n".join(lines))
    (out / "timing.json").write_text(json.dumps({"command": command, **timing}, indent=2) + "\n")


def main(args) -> int:
    specs = [parse_agent(text) for text in args.agents]
    work = Path(args.work or Path("runs") / time.strftime("compare-%Y%m%d-%H%M%S"))
    out = Path(args.out) if args.out else work
    (work / "models").mkdir(parents=True, exist_ok=True)
    command = "rsrl compare " + " ".join(shlex.quote(a) for a in sys.argv[2:])
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    timing: Dict = {"train": {}, "eval": {}, "reused": {}, "train_episodes": {}}
    episodes: List[Dict] = []
    started = time.monotonic()
    from .progress import bar
    seeds_bar = bar(len(specs) * args.seeds, "compare", unit="seed")      # a tqdm bar on a TTY, else None

    def say(line: str) -> None:
        if seeds_bar is not None:
            seeds_bar.write(line, file=sys.stdout)
        else:
            print(line, flush=True)

    for spec in specs:
        timing["train"][spec.label] = timing["eval"][spec.label] = 0.0
        timing["reused"][spec.label] = [0, 0]
        for seed in range(args.seeds):
            model = work / "models" / (f"{spec.slug}_seed{seed}" + (".zip" if spec.kind == "sb3" else ".pt"))
            if model.exists():
                timing["reused"][spec.label][0] += 1
            else:
                t0 = time.monotonic()
                info = (train_sb3 if spec.kind == "sb3" else train_rsrl)(spec, seed, args.budget,
                                                                         args.max_episode_steps, model)
                timing["train"][spec.label] += time.monotonic() - t0
                timing["train_episodes"].setdefault(spec.label, []).append(info.get("episodes"))
                say(f"[compare] trained {spec.label} seed {seed} ({time.monotonic() - t0:.0f} s)")
            done = work / "evaluations" / f"{spec.slug}_seed{seed}.json"
            if done.exists():
                found = json.loads(done.read_text())
                timing["reused"][spec.label][1] += 1
            else:
                t0 = time.monotonic()
                found = evaluate(spec, seed, model.resolve(), args, work)
                timing["eval"][spec.label] += time.monotonic() - t0
                done.parent.mkdir(parents=True, exist_ok=True)
                done.write_text(json.dumps(found) + "\n")
                mean = np.mean([e["return"] for e in found if e["pole_length"] == 0.5] or [np.nan])
                say(f"[compare] evaluated {spec.label} seed {seed} ({time.monotonic() - t0:.0f} s; mean "
                    f"return at 0.5 m {mean:.1f})")
            episodes += found
            if seeds_bar is not None:
                seeds_bar.update(1)
    if seeds_bar is not None:
        seeds_bar.close()
    timing["wall_seconds"] = time.monotonic() - started
    agents = [spec.label for spec in specs]
    rows = summarise(episodes, agents, [float(x) for x in args.lengths])
    write_report(out, rows, episodes, agents, args, command, timing)
    print((out / "report.md").read_text())
    print(f"[compare] wrote {out}/report.md, table.csv, returns.csv, figures/comparison.png")
    return 0
