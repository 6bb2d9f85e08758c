"""Cost of recording: evaluator CPU time and bag bytes per recorded step; memory of every node.

Runs env_node (lockstep, CartPole, 200-step cap, num_envs N) + agent_node (mode eval) + eval_node
(recording to a fresh MCAP bag in a temporary bag_dir) for --steps env-steps (entries answered)
and measures, in the same run (2 shared cores: compare the ratios, not the figures):
  - evaluator CPU seconds per recorded env-step: psutil cpu_times (user + system) of the eval
    process over the timed window / env-steps in it; next to the env node's and the agent's own
    CPU per step (the recorder should cost less than the loop it records);
  - bag bytes per env-step (the closed bag's size / env-steps recorded);
  - peak RSS of each node (sampled every 0.5 s) and its growth: RSS at the end vs after the first
    20 % of the steps (target flat: warm / end >= 0.95). The 1M-step growth is
    bench/bench_long_run.py's; this is the per-step cost at 100,000 steps.
  - lossless recording: the bag's distinct step entries, action entries and summaries against
    the env's and the agent's own counts (their shutdown log lines); lost and duplicated must
    be 0. --hog N runs N busy-loop processes (same priority) during the run: CPU starvation,
    the condition under which reliable KEEP_LAST queues used to lose messages.
Usage: source env.sh; python bench/bench_recording.py [--steps 100000] [--num-envs 8] [--hog 2]
       [--json bench/out/recording.json]
DDS stays on localhost with ROS_DOMAIN_ID from RSRL_BENCH_DOMAIN_ID, else a free domain it claims.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
from rsrl_common.dds_domain import claim_for_session  # noqa: E402  (env.sh puts it on the path)

DOMAIN_CLAIM = claim_for_session("RSRL_BENCH_DOMAIN_ID")  # a free domain unless you name one
REPO = Path(__file__).resolve().parents[1]


def _exe(pkg, name):
    from ament_index_python.packages import get_package_prefix
    return str(Path(get_package_prefix(pkg)) / "lib" / pkg / name)


LOGS: dict = {}


def _start(pkg, exe, ns, params, log_dir=None):
    args = [_exe(pkg, exe), "--ros-args", "-r", f"__ns:={ns}"]
    for k, v in params.items():
        args += ["-p", f"{k}:={v}"]
    out = subprocess.DEVNULL
    if log_dir is not None:
        LOGS[exe] = Path(log_dir) / f"{exe}.log"
        out = open(LOGS[exe], "wb")
    return subprocess.Popen(args, stdout=out, stderr=subprocess.STDOUT)


HOG = "import itertools\nfor _ in itertools.count(): pass\n"


def recorded_counts(bag_dir: Path) -> dict:
    """Distinct step entries, action entries and summaries in the bag(s), and repeats of them."""
    from rsrl_eval_node.bag_reader import read_bag
    steps = actions = summaries = repeated = 0
    for bag in sorted(bag_dir.glob("*.mcap")):
        contents = read_bag(bag)
        for ep in contents.episodes.values():
            steps += len(set(ep.steps))
            actions += len(set(ep.action_steps))
            repeated += (len(ep.steps) - len(set(ep.steps))) + (len(ep.action_steps) - len(set(ep.action_steps)))
            summaries += ep.summary is not None
    return {"step_entries": steps, "action_entries": actions, "summaries": summaries, "repeated": repeated}


def own_counts(num_envs: int) -> dict:
    """What the env and the agent say they published (their shutdown lines)."""
    import re
    env_log = LOGS["env_node"].read_text(errors="replace")
    agent_log = LOGS["agent_node"].read_text(errors="replace")
    steps = int(re.search(r"shutting down after (\d+) steps", env_log).group(1))
    m = re.search(r"published: (\d+) action entries, (\d+) summaries", agent_log)
    return {"step_entries": (steps + 1) * num_envs,  # the first observation, then one per step
            "action_entries": int(m.group(1)), "summaries": int(m.group(2))}


def _stop(process):
    if process.poll() is None:
        process.terminate()
        try:
            process.wait(30)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait(10)


def _cpu(p):
    t = p.cpu_times()
    return t.user + t.system


def run(steps: int, num_envs: int, bag_dir: Path, hogs: int = 0) -> dict:
    import psutil
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from rsrl_common.topics import EPISODE_SUMMARY, STREAM_QOS
    from rsrl_msgs.msg import EpisodeSummary

    ns = "/bench_recording"
    log_dir = bag_dir / "logs"
    log_dir.mkdir()
    procs = {"eval": _start("rsrl_eval_node", "eval_node", ns, {"bag_dir": str(bag_dir)}, log_dir),
             "env": _start("rsrl_env_node", "env_node", ns, {"max_episode_steps": 200, "num_envs": num_envs, "seed": 0},
                           log_dir)}
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node("bench_recording_listener", context=context)
    entries = [0]
    node.create_subscription(EpisodeSummary, f"{ns}/{EPISODE_SUMMARY}",
                             lambda m: entries.__setitem__(0, entries[0] + m.length + 1), STREAM_QOS)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    time.sleep(2.0)                                   # the recorder subscribes before the loop starts
    procs["agent"] = _start("rsrl_agent_node", "agent_node", ns, {"mode": "eval", "seed": 0, "log_every": 1000000},
                            log_dir)
    hog_procs = [subprocess.Popen([sys.executable, "-c", HOG]) for _ in range(hogs)]
    ps = {k: psutil.Process(p.pid) for k, p in procs.items()}
    rss = {k: [] for k in procs}
    try:
        deadline = time.monotonic() + 900
        while entries[0] == 0 and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
        start_entries, t0 = entries[0], time.perf_counter()
        cpu0 = {k: _cpu(p) for k, p in ps.items()}
        next_sample, warm = 0.0, None
        while entries[0] - start_entries < steps and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
            if time.perf_counter() >= next_sample:
                next_sample = time.perf_counter() + 0.5
                for k, p in ps.items():
                    rss[k].append(p.memory_info().rss)
                if warm is None and entries[0] - start_entries >= 0.2 * steps:
                    warm = {k: v[-1] for k, v in rss.items()}
            if any(p.poll() is not None for p in procs.values()):
                raise RuntimeError("a node exited during the run")
        seconds = time.perf_counter() - t0
        done = entries[0] - start_entries
        cpu = {k: _cpu(p) - cpu0[k] for k, p in ps.items()}
        end = {k: p.memory_info().rss for k, p in ps.items()}
    finally:
        for hog in hog_procs if "hog_procs" in locals() else []:
            hog.kill()
            hog.wait()
        for k in ("agent", "env", "eval"):
            if k in procs:
                _stop(procs[k])
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=context)
    bag_bytes = sum(f.stat().st_size for f in bag_dir.rglob("*.mcap"))
    recorded, published = recorded_counts(bag_dir), own_counts(num_envs)
    lost = {k: published[k] - recorded[k] for k in ("step_entries", "action_entries", "summaries")}
    return {"hogs": hogs, "recorded": recorded, "published": published, "lost": lost,
            "duplicated": recorded["repeated"], "num_envs": num_envs, "env_steps": done, "seconds": seconds, "env_steps_per_s": done / seconds,
            "cpu_seconds": cpu, "cpu_us_per_step": {k: 1e6 * v / done for k, v in cpu.items()},
            "bag_bytes": bag_bytes, "bag_bytes_per_step": bag_bytes / done,
            "rss_peak_mb": {k: max(v + [end[k]]) / 2**20 for k, v in rss.items()},
            "rss_warm_mb": {k: warm[k] / 2**20 for k in warm} if warm else {},
            "rss_end_mb": {k: v / 2**20 for k, v in end.items()}}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--steps", type=int, default=100_000, help="env-steps to record")
    parser.add_argument("--num-envs", type=int, default=8)
    parser.add_argument("--hog", type=int, default=0, help="busy-loop processes to run meanwhile")
    parser.add_argument("--json", default=str(REPO / "bench" / "out" / "recording.json"))
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="rsrl_bench_bags_") as tmp:
        r = run(args.steps, args.num_envs, Path(tmp), args.hog)
    us = r["cpu_us_per_step"]
    print(f"{r['env_steps']} env-steps (num_envs {r['num_envs']}) in {r['seconds']:.1f} s = {r['env_steps_per_s']:.0f}/s")
    print("CPU per env-step: " + ", ".join(f"{k} {v:.0f} us" for k, v in us.items()))
    print(f"bag: {r['bag_bytes'] / 2**20:.1f} MB = {r['bag_bytes_per_step']:.0f} bytes per env-step")
    print(f"with {r['hogs']} busy-loop processes: published {r['published']}; recorded {r['recorded']}; "
          f"lost {r['lost']}, duplicated {r['duplicated']}")
    for k in r["rss_end_mb"]:
        print(f"RSS {k:5s}: peak {r['rss_peak_mb'][k]:.0f} MB, after 20 % {r['rss_warm_mb'].get(k, float('nan')):.0f} MB, "
              f"end {r['rss_end_mb'][k]:.0f} MB")
    loop_us = us["env"] + us["agent"]
    targets = [{"name": "recording: loop CPU / evaluator CPU per step", "ratio": loop_us / us["eval"],
                "target": 1.0, "met": bool(loop_us / us["eval"] >= 1.0)}]
    for k in r["rss_end_mb"]:
        if k in r["rss_warm_mb"]:
            ratio = r["rss_warm_mb"][k] / r["rss_end_mb"][k]
            targets.append({"name": f"recording: {k} RSS flat (after 20 % / end)", "ratio": ratio,
                            "target": 0.95, "met": bool(ratio >= 0.95)})
    targets.append({"name": f"recording lossless under {r['hogs']} CPU hogs: lost + duplicated",
                    "value": sum(r["lost"].values()) + r["duplicated"], "target": 0,
                    "met": bool(sum(r["lost"].values()) == 0 and r["duplicated"] == 0)})
    r["targets"] = targets
    r["machine_note"] = "2 shared cores; figures vary with load, ratios are the point"
    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(json.dumps(r, indent=2) + "\n")
    print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
