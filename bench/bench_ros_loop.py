"""Steps/s of the training loop over ROS topics next to a bare rclpy ping-pong, same run.

Measures, on this machine and at this moment (2 shared cores: compare the ratios, not the figures):
  1. ping-pong: one process publishes an EnvStep (1 env, CartPole-sized), another answers each
     with an Action; round trips per second -- the ceiling of any lockstep loop over DDS;
  2. the real graph, env_node + agent_node in separate processes (lockstep, CartPole, 200-step
     cap) training R-REINFORCE and R-AC: environment steps per second (actions applied), timed
     from the first to the last EpisodeSummary; a step is one round trip plus the agent's
     act/observe (and R-AC's per-step update);
  3. the same agents in-process (local_loop), for the cost of going over topics.
Usage: source env.sh; python bench/bench_ros_loop.py [--episodes 60] [--json bench/out/ros_loop.json]
DDS stays on localhost with ROS_DOMAIN_ID from RSRL_BENCH_DOMAIN_ID (default 91).
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ["ROS_DOMAIN_ID"] = os.environ.get("RSRL_BENCH_DOMAIN_ID", "91")
REPO = Path(__file__).resolve().parents[1]
for pkg in ("rsrl_agent_node", "rsrl_env_node"):
    sys.path.insert(0, str(REPO / "src" / pkg))


def _step_message():
    from rsrl_common import arrays
    from rsrl_msgs.msg import EnvStep
    msg = EnvStep()
    msg.header.frame_id = "CartPole"
    msg.env_id, msg.episode, msg.step = arrays.uint32s([0]), arrays.uint32s([0]), arrays.uint32s([0])
    msg.observation_size = 4
    msg.observation = arrays.float64s([0.01, 0.02, 0.03, 0.04])
    msg.reward, msg.pole_length = arrays.float64s([1.0]), arrays.float64s([0.5])
    msg.terminated, msg.truncated = [False], [False]
    return msg


def pong() -> None:
    """Child: answer every EnvStep with an Action (as thin as an agent can be)."""
    import rclpy
    from rsrl_common import arrays
    from rsrl_common.topics import ACTION, ENV_STEP, STREAM_QOS
    from rclpy.executors import ExternalShutdownException
    from rsrl_msgs.msg import Action, EnvStep
    rclpy.init()
    node = rclpy.create_node("bench_pong")
    publisher = node.create_publisher(Action, "bench/" + ACTION, STREAM_QOS)

    def answer(msg):
        out = Action()
        out.env_id, out.episode, out.step = msg.env_id, msg.episode, msg.step
        out.action = arrays.int32s([1])
        publisher.publish(out)

    node.create_subscription(EnvStep, "bench/" + ENV_STEP, answer, STREAM_QOS)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):  # SIGTERM from the parent
        pass


def ping_pong(round_trips: int) -> float:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rsrl_common import arrays
    from rsrl_common.topics import ACTION, ENV_STEP, STREAM_QOS
    from rsrl_msgs.msg import Action, EnvStep
    child = subprocess.Popen([sys.executable, __file__, "--pong"], env=os.environ.copy())
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node("bench_ping", context=context)
    publisher = node.create_publisher(EnvStep, "bench/" + ENV_STEP, STREAM_QOS)
    msg = _step_message()
    state = {"n": 0, "t0": None, "t1": None}
    done = threading.Event()

    def on_answer(_):
        state["n"] += 1
        if state["n"] == 50:                       # warm-up done
            state["t0"] = time.perf_counter()
        if state["n"] == 50 + round_trips:
            state["t1"] = time.perf_counter()
            done.set()
            return
        msg.step = arrays.uint32s([state["n"]])
        publisher.publish(msg)

    node.create_subscription(Action, "bench/" + ACTION, on_answer, STREAM_QOS)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    try:
        deadline = time.monotonic() + 30
        while publisher.get_subscription_count() == 0 or node.count_publishers("bench/" + ACTION) == 0:
            executor.spin_once(timeout_sec=0.05)
            if time.monotonic() > deadline:
                raise RuntimeError("the pong process did not appear")
        time.sleep(0.5)
        publisher.publish(msg)
        while not done.is_set():
            executor.spin_once(timeout_sec=0.5)
        return round_trips / (state["t1"] - state["t0"])
    finally:
        child.terminate()
        child.wait(10)
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=context)


def ros_training(algorithm: str, episodes: int, params: dict, seed: int) -> dict:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from ament_index_python.packages import get_package_prefix
    from rsrl_common.topics import EPISODE_SUMMARY, STREAM_QOS
    from rsrl_msgs.msg import EpisodeSummary

    def exe(pkg, name):
        return str(Path(get_package_prefix(pkg)) / "lib" / pkg / name)

    ns = f"/bench_{algorithm}"
    env = subprocess.Popen([exe("rsrl_env_node", "env_node"), "--ros-args", "-p", "max_episode_steps:=200",
                            "-p", f"seed:={seed}", "-r", f"__ns:={ns}"], stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)
    agent_args = [exe("rsrl_agent_node", "agent_node"), "--ros-args", "-p", f"algorithm:={algorithm}",
                  "-p", f"seed:={seed}", "-p", f"max_episodes:={episodes}", "-p", "log_every:=1000000",
                  "-r", f"__ns:={ns}"]
    for k, v in params.items():
        agent_args += ["-p", f"{k}:={v}"]
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node("bench_listener", context=context)
    stamps, lengths = [], []
    node.create_subscription(EpisodeSummary, f"{ns}/{EPISODE_SUMMARY}",
                             lambda m: (stamps.append(time.perf_counter()), lengths.append(m.length)), STREAM_QOS)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    agent = subprocess.Popen(agent_args, stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + 600
        while len(stamps) < episodes and time.monotonic() < deadline and agent.poll() is None:
            executor.spin_once(timeout_sec=0.2)
        end = time.monotonic() + 5
        while len(stamps) < episodes and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.1)
    finally:
        for p in (agent, env):
            if p.poll() is None:
                p.terminate()
            p.wait(15)
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=context)
    if len(stamps) < 3:
        raise RuntimeError(f"{algorithm}: only {len(stamps)} episode summaries arrived")
    steps = sum(lengths[1:])                       # the episodes after the first summary
    seconds = stamps[-1] - stamps[0]
    round_trips = steps + len(lengths) - 1         # + the answered final entry of each episode
    return {"episodes": len(lengths), "steps": steps, "seconds": seconds, "steps_per_s": steps / seconds,
            "round_trips_per_s": round_trips / seconds}


def in_process(algorithm: str, episodes: int, params: dict, seed: int) -> dict:
    import torch
    from rsrl_agent_node.algorithms import make_agents
    from rsrl_agent_node.local_loop import run_episodes
    from rsrl_env_node.vector_env import make_vector_env
    torch.set_num_threads(1)
    agents = make_agents(algorithm, 4, 2, 16, seed=seed, **{k: float(v) for k, v in params.items()})
    env = make_vector_env("CartPole", num_envs=1, max_episode_steps=200, seed=seed)
    t0 = time.perf_counter()
    records = run_episodes(agents, env, episodes)[0]
    seconds = time.perf_counter() - t0
    steps = sum(r.length for r in records)
    return {"episodes": episodes, "steps": steps, "seconds": seconds, "steps_per_s": steps / seconds}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--episodes", type=int, default=60, help="training episodes per algorithm over topics")
    parser.add_argument("--round-trips", type=int, default=3000)
    parser.add_argument("--json", default=str(REPO / "bench" / "out" / "ros_loop.json"))
    parser.add_argument("--pong", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.pong:
        pong()
        return 0
    configs = {"r_reinforce": dict(beta=-0.1, lr_actor=0.01), "r_ac": dict(beta=-0.001, lr_actor=0.002, lr_critic=0.002)}
    result = {"machine_note": "2 shared cores; figures vary with load, ratios are the point",
              "ping_pong_round_trips_per_s": ping_pong(args.round_trips)}
    print(f"bare rclpy ping-pong (EnvStep -> Action, 2 processes): {result['ping_pong_round_trips_per_s']:.0f} round trips/s")
    for algorithm, params in configs.items():
        over_topics = ros_training(algorithm, args.episodes, params, seed=0)
        local = in_process(algorithm, args.episodes, params, seed=0)
        over_topics["ratio_to_ping_pong"] = over_topics["round_trips_per_s"] / result["ping_pong_round_trips_per_s"]
        over_topics["ratio_to_in_process"] = over_topics["steps_per_s"] / local["steps_per_s"]
        result[algorithm] = {"over_topics": over_topics, "in_process": local}
        print(f"{algorithm:12s} over topics: {over_topics['steps_per_s']:.0f} steps/s "
              f"({over_topics['round_trips_per_s']:.0f} round trips/s = {over_topics['ratio_to_ping_pong']:.2f} x ping-pong); "
              f"in-process: {local['steps_per_s']:.0f} steps/s (topics / in-process = {over_topics['ratio_to_in_process']:.3f})")
    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
