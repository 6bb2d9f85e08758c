"""What the training diagnostics cost the training loop: metrics off vs on, side by side, same run.

  1. over topics (env_node + agent_node, lockstep, num_envs 1, 200-step cap; bench_ros_loop's
     training graph): the same seed's training with the agent's `metrics_every` = 0 (off) and,
     at the same time in a second graph, with `metrics_every` = each value of --every
     (agent/metrics every that many updates; a listener in this process receives them, as a
     recorder would) or with tensorboard_dir set (one TensorBoard point per episode). Run side
     by side because on these shared 2-core machines one run's speed varied 4x between
     consecutive runs of the same mode; a pair sees the same load. Ratio = steps/s on / off,
     median over --repeats pairs (the agent process's CPU time per step is printed too).
     Target: the default metrics_every costs at most 5 % (ratio >= 0.95) for R-AC, which
     updates at every step (the REINFORCE family updates once per episode).
  2. in process (the sweep's loop, rsrl_agent_node.local_loop + TrainingCurves, K agents):
     agent-steps per CPU second without curves, with TrainingCurves.after_step at every step, and with the
     TensorBoard points of `rsrl sweep --tensorboard` every --sweep-every episodes.
Usage: source env.sh; python bench/bench_metrics.py [--episodes 200] [--repeats 3] [--every 1 10 100]
       [--algorithms r_ac r_reinforce] [--json bench/out/metrics.json]
DDS stays on localhost with ROS_DOMAIN_ID from RSRL_BENCH_DOMAIN_ID, else a free domain it claims.
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
import threading
import time
from pathlib import Path
from statistics import median

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_ros_loop as loop  # noqa: E402  (claims the DDS domain before rclpy starts)

REPO = Path(__file__).resolve().parents[1]
CONFIGS = {"r_ac": dict(beta=-0.001, lr_actor=0.00025, lr_critic=0.0025),
           "r_reinforce": dict(beta=-0.1, lr_actor=0.01)}
TARGET = 0.95


class MetricsListener(loop._Listener):
    """bench_ros_loop's EpisodeSummary listener, also receiving every AgentMetrics."""

    def __init__(self, ns: str):
        super().__init__(ns)
        from rsrl_common.topics import AGENT_METRICS, STREAM_QOS
        from rsrl_msgs.msg import AgentMetrics
        self.metrics = 0
        self.node.create_subscription(AgentMetrics, f"{ns}/{AGENT_METRICS}", self._count, STREAM_QOS)

    def _count(self, msg) -> None:
        self.metrics += 1


def _cpu_seconds(process) -> float:
    times = process.cpu_times()
    return times.user + times.system


def training(algorithm: str, episodes: int, seed: int, agent_extra: dict, tag: str) -> dict:
    """One training run over topics, between the first and the last EpisodeSummary: steps/s (wall)
    and the agent process's CPU seconds per step (user + system, read as the summaries arrive)."""
    import psutil

    ns = f"/bench_metrics_{algorithm}_{tag}"
    agent_params = {"algorithm": algorithm, "seed": seed, "max_episodes": episodes, "log_every": 1000000,
                    **CONFIGS[algorithm], **agent_extra}
    env, start_agent = loop._start(ns, {"max_episode_steps": 200, "seed": seed}, agent_params, "processes")
    listener = MetricsListener(ns)
    agent = start_agent()
    process = psutil.Process(agent.pid)
    cpu_at: dict[int, float] = {}    # summaries received -> agent CPU seconds then
    try:
        deadline = time.monotonic() + 600
        while len(listener.summaries) < episodes and time.monotonic() < deadline and agent.poll() is None:
            listener.executor.spin_once(timeout_sec=0.1)
            n = len(listener.summaries)
            if n and n not in cpu_at and n < episodes:   # the last one: the agent may be gone
                try:
                    cpu_at[n] = _cpu_seconds(process)
                except psutil.Error:
                    break
        end = time.monotonic() + 1.0   # the last summaries and metrics messages
        while time.monotonic() < end:
            listener.executor.spin_once(timeout_sec=0.05)
    finally:
        for p in {agent, env}:
            loop._stop(p)
        listener.close()
    summaries = listener.summaries
    if len(summaries) < 3 or len(cpu_at) < 2:
        raise RuntimeError(f"{algorithm} {tag}: only {len(summaries)} episode summaries arrived")
    lengths = [m.length for _, m in summaries][:episodes]
    steps = sum(lengths[1:])
    seconds = summaries[-1][0] - summaries[0][0]
    first, last = min(cpu_at), max(cpu_at)   # CPU between the first and a late summary
    cpu_steps = sum(lengths[first:last])
    return {"mode": tag, "episodes": len(lengths), "steps": steps, "seconds": seconds,
            "steps_per_s": steps / seconds, "metrics_received": listener.metrics,
            "cpu_steps": cpu_steps, "cpu_seconds": cpu_at[last] - cpu_at[first],
            "cpu_us_per_step": 1e6 * (cpu_at[last] - cpu_at[first]) / cpu_steps}


def paired(algorithm: str, episodes: int, seed: int, extra: dict, tag: str, on_first: bool) -> tuple[dict, dict]:
    """The same training run with metrics off and with `extra`, side by side at the same time (two
    graphs, two namespaces), so that both see the same load of the shared machine; on_first:
    which graph is started first (alternated between repeats)."""
    results: dict = {}

    def run(name, agent_extra):
        results[name] = training(algorithm, episodes, seed, agent_extra, f"{name}_{tag}")

    threads = [threading.Thread(target=run, args=("off", {"metrics_every": 0})),
               threading.Thread(target=run, args=("on", extra))]
    if on_first:
        threads.reverse()
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    if set(results) != {"off", "on"}:
        raise RuntimeError(f"{algorithm} {tag}: a run of the pair failed")
    return results["off"], results["on"]


def over_topics(algorithm: str, episodes: int, repeats: int, every: list[int], seed: int) -> dict:
    # "off / off": both graphs without metrics, the noise floor of a pair (should be ~1.0)
    modes = {"off / off": {"metrics_every": 0}, **{f"every {n}": {"metrics_every": n} for n in every}}
    runs: dict[str, list] = {m: [] for m in modes}
    with tempfile.TemporaryDirectory() as tb:
        modes["tensorboard"] = {"metrics_every": 0, "tensorboard_dir": tb}
        runs["tensorboard"] = []
        for r in range(repeats):
            for mode, extra in modes.items():
                tag = mode.replace(" / ", "_").replace(" ", "_")
                off, on = paired(algorithm, episodes, seed, extra, f"{tag}_{r}", on_first=r % 2 == 1)
                runs[mode].append({"off": off, "on": on, "ratio": on["steps_per_s"] / off["steps_per_s"],
                                   "cpu_ratio": off["cpu_us_per_step"] / on["cpu_us_per_step"]})
                print(f"  {algorithm} {mode:>11} pair {r}: off {off['steps_per_s']:.0f} steps/s "
                      f"({off['cpu_us_per_step']:.0f} CPU us/step), on {on['steps_per_s']:.0f} steps/s "
                      f"({on['cpu_us_per_step']:.0f} CPU us/step): ratio {runs[mode][-1]['ratio']:.3f}, "
                      f"{on['metrics_received']} metrics received", flush=True)
    summary = {mode: {"ratio_to_off": median(r["ratio"] for r in rs),
                      "cpu_ratio_to_off": median(r["cpu_ratio"] for r in rs),
                      "ratios": [r["ratio"] for r in rs],
                      "median_steps_per_s": median(r["on"]["steps_per_s"] for r in rs),
                      "median_off_steps_per_s": median(r["off"]["steps_per_s"] for r in rs),
                      "metrics_received": [r["on"]["metrics_received"] for r in rs]} for mode, rs in runs.items()}
    return {"algorithm": algorithm, "episodes": episodes, "repeats": repeats, "runs": runs, "summary": summary}


def in_process(K: int, steps: int, sweep_every: int, seed: int = 0) -> dict:
    """The sweep's loop for R-AC with K agents: plain, + TrainingCurves.after_step (R-AC's metrics
    read every 10th update, as `rsrl sweep --tensorboard` does), + TensorBoard points."""
    import numpy as np
    import torch

    from rsrl_agent_node.algorithms import METRIC_NAMES, make_agents
    from rsrl_agent_node.local_loop import step as loop_step
    from rsrl_agent_node.training_metrics import TensorBoardRuns, TrainingCurves, sample_for
    from rsrl_env_node.vector_env import make_vector_env
    torch.set_num_threads(1)

    def run(mode: str, log_dir: str) -> float:
        agents = make_agents("r_ac", 4, 2, 16, beta=-0.001, lr_actor=0.00025, lr_critic=0.0025,
                             seed=list(range(seed, seed + K)), critic_hidden=64)
        env = make_vector_env("CartPole", K, 200, 0.5, "paper")
        obs = env.reset(seed=seed)
        curves = TrainingCurves(K, METRIC_NAMES, every=sweep_every, sample=sample_for(agents)) if mode != "plain" else None
        runs = TensorBoardRuns(log_dir, [f"agent{k}" for k in range(K)]) if mode == "tensorboard" else None
        count = np.zeros(K, dtype=np.int64)
        t0 = time.process_time()
        for _ in range(steps):
            obs, reward, terminated, truncated = loop_step(agents, env, obs)
            if curves is not None:
                curves.after_step(agents)
            done = terminated | truncated
            if done.any():
                ids = np.flatnonzero(done)
                count[ids] += 1
                if curves is not None:
                    points = curves.episodes_ended(ids, agents.last_episode_return.numpy()[ids],
                                                   agents.last_episode_length.numpy()[ids], count[ids])
                    if runs is not None:
                        for k, at, scalars in points:
                            runs.write(k, at, scalars)
        seconds = time.process_time() - t0
        if runs is not None:
            runs.close()
        return K * steps / seconds

    out: dict = {"K": K, "steps": steps, "sweep_every": sweep_every, "agent_steps_per_s": {}}
    with tempfile.TemporaryDirectory() as tb:
        for mode in ("plain", "curves", "tensorboard", "plain", "curves", "tensorboard"):
            out["agent_steps_per_s"].setdefault(mode, []).append(run(mode, tb))
    best = {m: max(v) for m, v in out["agent_steps_per_s"].items()}
    out["ratio_to_plain"] = {m: best[m] / best["plain"] for m in best}
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--every", type=int, nargs="+", default=[1, 10, 100])
    parser.add_argument("--algorithms", nargs="+", default=["r_ac", "r_reinforce"], choices=sorted(CONFIGS))
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--K", type=int, default=64, help="agents of the in-process (sweep) part")
    parser.add_argument("--sweep-steps", type=int, default=1000)
    parser.add_argument("--sweep-every", type=int, default=10)
    parser.add_argument("--json", default=str(REPO / "bench" / "out" / "metrics.json"))
    args = parser.parse_args()

    from rsrl_agent_node.node import METRICS_EVERY
    result = {"default_metrics_every": METRICS_EVERY, "target_ratio": TARGET, "over_topics": [], "in_process": None}
    print(f"over topics: {args.episodes} training episodes per run, {args.repeats} alternating repeats; "
          f"default metrics_every {METRICS_EVERY}", flush=True)
    for algorithm in args.algorithms:
        result["over_topics"].append(over_topics(algorithm, args.episodes, args.repeats,
                                                 sorted(set(args.every) | {METRICS_EVERY}), args.seed))
    print(f"in process (rsrl sweep's loop): R-AC, K = {args.K}, {args.sweep_steps} batched steps", flush=True)
    result["in_process"] = in_process(args.K, args.sweep_steps, args.sweep_every)

    print("\n== steps/s with metrics on relative to off, run side by side (median of the pairs)")
    targets = []
    for entry in result["over_topics"]:
        for mode, s in entry["summary"].items():
            print(f"  {entry['algorithm']:<12} {mode:>11}: {s['median_steps_per_s']:6.0f} steps/s beside "
                  f"{s['median_off_steps_per_s']:6.0f} off: ratio {s['ratio_to_off']:.3f} (pairs "
                  f"{', '.join(f'{r:.3f}' for r in s['ratios'])}); agent CPU per step ratio {s['cpu_ratio_to_off']:.3f}")
        ratio = entry["summary"][f"every {METRICS_EVERY}"]["ratio_to_off"]
        targets.append({"name": f"{entry['algorithm']} metrics_every {METRICS_EVERY} vs off (steps/s side by side)",
                        "ratio": ratio,
                        "target": TARGET, "met": bool(ratio >= TARGET)})
    ip = result["in_process"]
    for mode, ratio in ip["ratio_to_plain"].items():
        print(f"  sweep loop K={ip['K']} {mode:>11}: {max(ip['agent_steps_per_s'][mode]):9.0f} agent-steps per CPU s  "
              f"ratio {ratio:.3f}")
    result["targets"] = targets
    for t in targets:
        print(f"target {t['name']}: ratio {t['ratio']:.3f} >= {t['target']}: {'met' if t['met'] else 'NOT met'}")
    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(json.dumps(result, indent=1))
    print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
