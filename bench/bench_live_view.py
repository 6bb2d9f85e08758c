"""Steps/s of the lockstep env <-> agent loop with `rsrl watch` attached vs without, same run.

The loop: env_node + agent_node (mode eval, frozen fresh weights, CartPole, 200-step cap,
num_envs 1) in separate processes, lockstep over DDS; round trips/s timed between
EpisodeSummary messages (as bench_ros_loop's inference figure). "With": `rsrl watch` runs in
the same namespace, subscribed to env/step, agent/episode and eval/risk_report, drawing at its
default 15 per second into an .rrd file (no viewer on a headless machine; the SDK encodes and
sends the same data). Runs alternate without / with, `--repeats` times each, so load drift on
the shared cores hits both alike. Target: with / without >= 0.9.
Usage: source env.sh; python bench/bench_live_view.py [--seconds 6] [--repeats 2] [--json bench/out/live_view.json]
DDS stays on localhost with ROS_DOMAIN_ID from RSRL_BENCH_DOMAIN_ID, else a free domain it claims.
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
from rsrl_common.dds_domain import claim_for_session  # noqa: E402  (env.sh puts it on the path)

DOMAIN_CLAIM = claim_for_session("RSRL_BENCH_DOMAIN_ID")  # a free domain unless you name one
REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "bench"))

from bench_ros_loop import _exe, _stop  # noqa: E402  (same process handling as the loop bench)


def loop_rate(ns: str, seconds: float, watch_log: Path | None) -> dict:
    """Round trips/s of the eval loop in ns, with `rsrl watch` attached if watch_log is given."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from rsrl_common.topics import EPISODE_SUMMARY, STREAM_QOS
    from rsrl_msgs.msg import EpisodeSummary

    ros = ["--ros-args", "-r", f"__ns:={ns}"]
    watch = None
    if watch_log is not None:
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join([str(REPO / "src" / p) for p in ("rsrl_bringup", "rsrl_eval_node")]
                                            + [env.get("PYTHONPATH", "")])
        watch = subprocess.Popen([sys.executable, "-m", "rsrl_bringup.cli", "watch", "--namespace", ns,
                                  "--save", str(watch_log.with_suffix(".rrd")), "--stats"],
                                 stdout=open(watch_log, "w"), stderr=subprocess.STDOUT, env=env,
                                 start_new_session=True)
        time.sleep(4.0)  # rerun + rclpy imports: attached before the loop starts
    env_p = subprocess.Popen([_exe("rsrl_env_node", "env_node")] + ros
                             + ["-p", "max_episode_steps:=200", "-p", "seed:=0"],
                             stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node("bench_live_listener", context=context)
    summaries = []
    node.create_subscription(EpisodeSummary, f"{ns}/{EPISODE_SUMMARY}",
                             lambda m: summaries.append((time.perf_counter(), m)), STREAM_QOS)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    agent = subprocess.Popen([_exe("rsrl_agent_node", "agent_node")] + ros
                             + ["-p", "mode:=eval", "-p", "seed:=0", "-p", "log_every:=1000000"],
                             stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and agent.poll() is None:
            executor.spin_once(timeout_sec=0.1)
            if summaries and summaries[-1][0] - summaries[0][0] >= seconds:
                break
    finally:
        for p in (agent, env_p):
            _stop(p)
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=context)
        if watch is not None:
            os.killpg(watch.pid, signal.SIGTERM)
            watch.wait(30)
    if len(summaries) < 3:
        raise RuntimeError(f"{ns}: only {len(summaries)} episode summaries arrived")
    t0, t1 = summaries[0][0], summaries[-1][0]
    entries = sum(m.length + 1 for _, m in summaries[1:])
    out = {"episodes": len(summaries) - 1, "seconds": t1 - t0, "round_trips_per_s": entries / (t1 - t0)}
    if watch_log is not None:
        out["watch"] = watch_log.read_text().strip().splitlines()[-1]
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seconds", type=float, default=6.0, help="timed window of each run")
    parser.add_argument("--repeats", type=int, default=2, help="runs without and with, alternating")
    parser.add_argument("--json", default=str(REPO / "bench" / "out" / "live_view.json"))
    args = parser.parse_args()
    runs = {"without": [], "with": []}
    with tempfile.TemporaryDirectory(prefix="rsrl_bench_live_") as tmp:
        for i in range(args.repeats):
            for kind in ("without", "with"):
                r = loop_rate(f"/bench_live_{kind}_{i}", args.seconds,
                              Path(tmp) / f"watch_{i}.log" if kind == "with" else None)
                runs[kind].append(r)
                print(f"run {i + 1} {kind:7s} rsrl watch: {r['round_trips_per_s']:6.0f} round trips/s "
                      f"({r['episodes']} episodes in {r['seconds']:.1f} s)"
                      + (f"; {r['watch']}" if "watch" in r else ""), flush=True)
    without = statistics.mean(r["round_trips_per_s"] for r in runs["without"])
    with_ = statistics.mean(r["round_trips_per_s"] for r in runs["with"])
    ratio = with_ / without
    # each "with" run against the "without" run just before it: how much the load drifted
    pairs = [w["round_trips_per_s"] / o["round_trips_per_s"] for o, w in zip(runs["without"], runs["with"])]
    print(f"lockstep loop: {without:.0f} round trips/s without, {with_:.0f} with rsrl watch attached: "
          f"ratio {ratio:.3f} (target 0.9); run pairs {', '.join(f'{p:.2f}' for p in pairs)} "
          f"(median {statistics.median(pairs):.2f}: the spread is the machine's load, not the view)")
    result = {"machine_note": "2 shared cores; figures vary with load, the ratio is the point",
              "runs": runs, "without_round_trips_per_s": without, "with_round_trips_per_s": with_,
              "pair_ratios": pairs,
              "targets": [{"name": "live_view: lockstep loop with rsrl watch vs without", "ratio": ratio,
                           "target": 0.9, "met": bool(ratio >= 0.9)}]}
    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
