"""Steps/s of the env <-> agent loop over ROS topics next to a bare rclpy ping-pong, same run.

Measures, on this machine and at this moment (2 shared cores: compare the ratios, not the figures):
  1. ping-pong, per message size N (num_envs 1, 8, 64): one process publishes an EnvStep of N
     CartPole entries, another answers each with an Action of N entries (both as thin as rclpy
     allows); round trips per second -- the ceiling of any lockstep loop over DDS with that
     message -- once spun by rclpy's SingleThreadedExecutor (the reference of the targets) and
     once by its experimental EventsExecutor; and with the EventsExecutor, both sides taking and
     publishing CDR bytes as the env and agent nodes do (rsrl_common.cdr): the ceiling of the nodes;
  2. inference only: env_node + agent_node (mode eval, frozen fresh weights), as two processes
     and in one (`rsrl_bringup env_agent`), lockstep, 200-step cap, num_envs N: round trips/s
     (messages answered) and env-steps/s (N entries answered per round trip), counted by the env
     over --seconds while nothing listens to the loop (ros_inference says how), with the nodes'
     `executor` parameter at each value of --executors;
     targets: round trips >= 1.0 x ping-pong (N = 1), env-steps >= 6 x (N = 8), 40 x (N = 64);
  3. training over topics (R-REINFORCE, R-AC; num_envs 1): steps/s (actions applied) next to the
     same agents in-process (rsrl_agent_node.local_loop), measured right before each run over
     topics, and to the ping-pong of one entry;
     targets: R-REINFORCE >= 0.8 x ping-pong (one round trip per step), R-AC >= 0.5 x in-process;
  4. rsrl_gym (--gym runs only this part): a Gymnasium step over ROS (gymnasium.make("rsrl/CartPole-v1"),
     random actions) with the env node in this process under one executor (start_node=True) and as a
     second process (start_node="process"), next to the two-process SingleThreadedExecutor ping-pong;
     and SB3 PPO's training steps/s through rsrl_gym (one process) next to PPO on
     gymnasium.make("CartPole-v1"), same seed and settings, measured one after the other;
     targets: one process >= 0.8 x ping-pong, PPO through rsrl_gym >= 0.5 x PPO on gymnasium;
  6. MuJoCo (--mujoco runs only this part): the eval-mode loop of part 2 on InvertedPendulum-v5
     (env node + agent node with a Gaussian policy, one process, EventsExecutor) at num_envs 1 and 8,
     next to gymnasium's own step() rate of gymnasium.make("InvertedPendulum-v5") with random
     actions (resets included), measured in the same run;
     targets: num_envs 1 >= 0.5 x gymnasium's rate, num_envs 8 env-steps >= 2 x it;
  5. probes (informative, no target): the num_envs 64 loop timed by a listener of every
     EpisodeSummary (what observing costs it); the agent's eval answer to one message
     back to back and after a 0.3 / 1 ms pause (what waiting does to the code that runs next),
     and the ping-pong and the num_envs 1 loop with every CPU kept awake by a nice-19 busy loop
     (how much of a round trip is the waking of idle virtual CPUs).
Usage: source env.sh; python bench/bench_ros_loop.py [--seconds 6] [--episodes 100] [--executors single events]
       [--layouts processes one_process] [--no-probes] [--gym] [--mujoco] [--json bench/out/ros_loop.json]
DDS stays on localhost with ROS_DOMAIN_ID from RSRL_BENCH_DOMAIN_ID, else a free domain it claims.
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from statistics import median

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
from rsrl_common.dds_domain import claim_for_session  # noqa: E402  (env.sh puts it on the path)

DOMAIN_CLAIM = claim_for_session("RSRL_BENCH_DOMAIN_ID")  # a free domain unless you name one
REPO = Path(__file__).resolve().parents[1]
for pkg in ("rsrl_agent_node", "rsrl_env_node"):
    sys.path.insert(0, str(REPO / "src" / pkg))

SIZES = (1, 8, 64)
EXECUTORS = ("single", "events")   # = rsrl_common.spin.EXECUTORS (not imported here: it loads rclpy)
LAYOUTS = ("processes", "one_process")
LAYOUT_NAMES = {"processes": "two processes", "one_process": "one process"}
CONFIGS = {"r_reinforce": dict(beta=-0.1, lr_actor=0.01),
           "r_ac": dict(beta=-0.001, lr_actor=0.002, lr_critic=0.002)}


def _step_message(n: int):
    import numpy as np

    from rsrl_common import arrays
    from rsrl_msgs.msg import EnvStep
    msg = EnvStep()
    msg.header.frame_id = "CartPole"
    msg.env_id = arrays.uint32s(np.arange(n))
    msg.episode, msg.step = arrays.uint32s(np.zeros(n)), arrays.uint32s(np.zeros(n))
    msg.observation_size = 4
    msg.observation = arrays.float64s(np.full(4 * n, 0.01))
    msg.reward, msg.pole_length = arrays.float64s(np.ones(n)), arrays.float64s(np.full(n, 0.5))
    msg.terminated, msg.truncated = [False] * n, [False] * n
    return msg


def _executor(kind: str, context=None):
    from rsrl_common.spin import make_executor  # the nodes' own choice of executor
    return make_executor(kind, context)


def _add_pong(node, raw: bool = False) -> None:
    """Answer every EnvStep with an Action of as many entries (as thin as an agent can be).
    raw: take and publish the messages as CDR bytes, as the env and agent nodes do (rsrl_common.cdr)."""
    from rsrl_common import arrays
    from rsrl_common.cdr import MessageCodec
    from rsrl_common.topics import ACTION, ENV_STEP, STREAM_QOS
    from rsrl_msgs.msg import Action, EnvStep
    publisher = node.create_publisher(Action, "bench/" + ACTION, STREAM_QOS)
    steps, actions = MessageCodec(EnvStep), MessageCodec(Action)
    fields = {name: 0 for name in actions.fields}
    fields["header.frame_id"], fields["action_values"] = "", []   # discrete kinds: no continuous actions

    def answer(msg):
        out = Action()
        out.env_id, out.episode, out.step = msg.env_id, msg.episode, msg.step
        out.action = arrays.int32s([1] * len(msg.env_id))
        publisher.publish(out)

    def answer_raw(data):
        step = steps.decode(data)
        fields["env_id"], fields["episode"], fields["step"] = step["env_id"], step["episode"], step["step"]
        fields["action"] = [1] * len(step["env_id"])
        publisher.publish(actions.encode(fields))

    node.create_subscription(EnvStep, "bench/" + ENV_STEP, answer_raw if raw else answer, STREAM_QOS, raw=raw)


def pong(kind: str, raw: bool = False) -> None:
    """Child: the pong node of a two-process ping-pong."""
    import rclpy
    from rclpy.executors import ExternalShutdownException
    rclpy.init()
    node = rclpy.create_node("bench_pong")
    _add_pong(node, raw)
    executor = _executor(kind)
    executor.add_node(node)
    try:
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.5)
    except (KeyboardInterrupt, ExternalShutdownException):  # SIGTERM from the parent
        pass
    except RuntimeError:   # rclpy's RCLError: the SIGTERM shut the context down inside a wait
        if rclpy.ok():
            raise


def ping_pong(n: int, round_trips: int, kind: str = "single", layout: str = "processes", raw: bool = False) -> float:
    """Round trips/s of an EnvStep of n entries answered by an Action; the pong node in a child
    process (layout 'processes'), or in this process under the same executor ('one_process').
    raw: both sides take and publish CDR bytes (rsrl_common.cdr), as the env and agent nodes do;
    otherwise rclpy's message objects (the issue's reference)."""
    import rclpy
    from rclpy.serialization import serialize_message

    from rsrl_common import arrays
    from rsrl_common.cdr import MessageCodec
    from rsrl_common.topics import ACTION, ENV_STEP, STREAM_QOS
    from rsrl_msgs.msg import Action, EnvStep
    child = None
    if layout == "processes":   # the child must join this process's domain, not claim one of its own
        child = subprocess.Popen([sys.executable, __file__, "--pong", kind] + (["--raw"] if raw else []),
                                 env=dict(os.environ, RSRL_BENCH_DOMAIN_ID=os.environ["ROS_DOMAIN_ID"]))
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node("bench_ping", context=context)
    nodes = [node]
    if layout == "one_process":
        nodes.append(rclpy.create_node("bench_pong", context=context))
        _add_pong(nodes[1], raw)
    publisher = node.create_publisher(EnvStep, "bench/" + ENV_STEP, STREAM_QOS)
    msg = _step_message(n)
    codec = MessageCodec(EnvStep)
    fields = codec.decode(serialize_message(msg))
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
        if raw:
            fields["step"] = [state["n"]] * n
            publisher.publish(codec.encode(fields))
            return
        msg.step = arrays.uint32s([state["n"]] * n)
        publisher.publish(msg)

    node.create_subscription(Action, "bench/" + ACTION, on_answer, STREAM_QOS, raw=raw)
    executor = _executor(kind, context)
    for each in nodes:
        executor.add_node(each)
    try:
        deadline = time.monotonic() + 30
        while publisher.get_subscription_count() == 0 or node.count_publishers("bench/" + ACTION) == 0:
            executor.spin_once(timeout_sec=0.05)
            if time.monotonic() > deadline:
                raise RuntimeError("the pong node did not appear")
        time.sleep(0.5)
        publisher.publish(msg)
        deadline = time.monotonic() + 120
        while not done.is_set():
            executor.spin_once(timeout_sec=0.5)
            if time.monotonic() > deadline:
                raise RuntimeError(f"ping-pong of {n} entries did not finish in 120 s")
        return round_trips / (state["t1"] - state["t0"])
    finally:
        if child is not None:
            _stop(child)
        executor.shutdown()
        for each in nodes:
            each.destroy_node()
        rclpy.shutdown(context=context)


def cold_probe(pauses=(0.0, 0.0003, 0.001), calls: int = 2000) -> dict:
    """Median time of the agent's eval answer to an 8-environment message (OnlineAgent.answer_step),
    called back to back and after sleeping `pause` seconds before each call. In the loop every
    callback runs after its process waited for the other one; on these virtual CPUs code that
    runs after a wait is several times slower than the same code back to back."""
    import numpy as np
    import torch

    from rsrl_agent_node.algorithms import make_agents
    from rsrl_agent_node.protocol import OnlineAgent, StepArrays
    torch.set_num_threads(1)
    n = 8
    online = OnlineAgent(make_agents("r_ac", 4, 2, 16, beta=-0.01, seed=0), 0.99, mode="eval")
    ids, zeros = np.arange(n), np.zeros(n, dtype=np.int64)
    obs, ones, no, half = np.zeros((n, 4)), np.ones(n), np.zeros(n, dtype=bool), np.full(n, 0.5)
    t = 0
    out = {}
    for pause in pauses:
        times = []
        for _ in range(calls):
            step = StepArrays(ids, zeros, np.full(n, t, dtype=np.int64), obs, ones, no, no, half)
            t += 1
            if pause:
                time.sleep(pause)
            start = time.perf_counter()
            online.answer_step(step)
            times.append(time.perf_counter() - start)
        out[f"{pause * 1e3:g}_ms"] = float(np.median(times)) * 1e6
    print("cold-start probe: the agent's answer to an 8-environment message takes (median) "
          + ", ".join(f"{v:.0f} us {'back to back' if k == '0_ms' else 'after sleeping ' + k.replace('_', ' ')}"
                      for k, v in out.items()), flush=True)
    return out


def keep_cpus_awake() -> list:
    """One nice-19 busy loop per CPU: it yields to every other runnable thread, but no CPU idles."""
    return [subprocess.Popen(["nice", "-n", "19", sys.executable, "-c", "while True: pass"])
            for _ in range(os.cpu_count() or 1)]


def _stop(process) -> None:
    if process.poll() is None:
        process.terminate()
        try:
            process.wait(10)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait(10)


def _exe(pkg, name):
    from ament_index_python.packages import get_package_prefix
    return str(Path(get_package_prefix(pkg)) / "lib" / pkg / name)


def _start(ns: str, env_params: dict, agent_params: dict, layout: str, env_output=subprocess.DEVNULL):
    """Start env + agent under ns (layout 'processes': `env_node` and `agent_node`; 'one_process':
    `rsrl_bringup env_agent`); returns (env process, agent process), the same one in one process.
    The agent is started by the caller's start_agent() so that a listener can come up between."""
    def args(params):
        out = ["--ros-args", "-r", f"__ns:={ns}"]
        for k, v in params.items():
            out += ["-p", f"{k}:={v}"]
        return out

    if layout == "one_process":   # both nodes' parameters as `-p NODE:name:=value`
        pair = args({}) + [a for k, v in env_params.items() for a in ("-p", f"rsrl_env:{k}:={v}")] \
            + [a for k, v in agent_params.items() for a in ("-p", f"rsrl_agent:{k}:={v}")]
        env = subprocess.Popen([_exe("rsrl_bringup", "env_agent")] + pair, stdout=env_output,
                               stderr=subprocess.STDOUT, text=True)
        return env, lambda: env
    env = subprocess.Popen([_exe("rsrl_env_node", "env_node")] + args(env_params), stdout=env_output,
                           stderr=subprocess.STDOUT, text=True)
    return env, lambda: subprocess.Popen([_exe("rsrl_agent_node", "agent_node")] + args(agent_params),
                                         stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)


class _Listener:
    """A node of this process collecting (arrival time, EpisodeSummary) of namespace ns."""

    def __init__(self, ns: str):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        from rsrl_common.topics import EPISODE_SUMMARY, STREAM_QOS
        from rsrl_msgs.msg import EpisodeSummary
        self.summaries: list = []
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node("bench_listener", context=self.context)
        self.subscription = self.node.create_subscription(
            EpisodeSummary, f"{ns}/{EPISODE_SUMMARY}", lambda m: self.summaries.append((time.perf_counter(), m)),
            STREAM_QOS)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def spin_until(self, until, process, timeout: float = 600) -> None:
        deadline = time.monotonic() + timeout
        while not until(self.summaries) and time.monotonic() < deadline and process.poll() is None:
            self.executor.spin_once(timeout_sec=0.1)
        end = time.monotonic() + 3
        while not until(self.summaries) and time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.1)

    def stop_listening(self) -> None:
        self.node.destroy_subscription(self.subscription)

    def close(self) -> None:
        import rclpy
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


def _graph(ns: str, env_params: dict, agent_params: dict, until, layout: str = "processes") -> list:
    """Start env + agent, collect (time, EpisodeSummary) until until(summaries) is true."""
    env, start_agent = _start(ns, env_params, agent_params, layout)
    listener = _Listener(ns)
    agent = start_agent()
    try:
        listener.spin_until(until, agent)
    finally:
        for p in {agent, env}:
            _stop(p)
        listener.close()
    return listener.summaries


def ros_inference(n: int, seconds: float, executor: str, layout: str = "processes") -> dict:
    """Eval-mode loop with num_envs n, counted by the env itself over `seconds` while nothing else
    listens: a listener receiving every EpisodeSummary (2-3 per round trip at num_envs 64) took
    CPU from the loop on these 2 cores and slowed it by a quarter.

    Start: the first summary of an episode 0 that arrives (every environment starts together, so
    that episode ended when the env had taken `length` steps); then the listener unsubscribes.
    End: SIGINT to the env after `seconds`; its shutdown line says how many steps it took (one per
    round trip)."""
    import re
    import tempfile
    with tempfile.TemporaryFile("w+") as env_log:
        env, start_agent = _start(f"/bench_eval_{n}", {"max_episode_steps": 200, "num_envs": n, "seed": 0,
                                                      "executor": executor},
                                  {"mode": "eval", "seed": 0, "log_every": 1000000, "executor": executor},
                                  layout, env_output=env_log)
        listener = _Listener(f"/bench_eval_{n}")
        agent = start_agent()
        try:
            listener.spin_until(lambda got: any(m.episode == 0 for _, m in got), agent, timeout=120)
            listener.stop_listening()
            first = [(t, m) for t, m in listener.summaries if m.episode == 0]
            if not first:
                raise RuntimeError(f"num_envs {n}: no summary of a first episode arrived")
            t0, start_round_trips = first[0][0], first[0][1].length
            time.sleep(max(0.0, t0 + seconds - time.perf_counter()))
            t1 = time.perf_counter()
            env.send_signal(signal.SIGINT)
            env.wait(30)
        finally:
            for p in {agent, env}:
                _stop(p)
            listener.close()
        env_log.seek(0)
        found = re.search(r"rsrl_env\]: shutting down after (\d+) steps", env_log.read())
    if found is None:
        raise RuntimeError(f"num_envs {n}: the env did not report its steps")
    round_trips = int(found.group(1)) - start_round_trips
    return {"num_envs": n, "executor": executor, "layout": layout, "seconds": t1 - t0, "round_trips": round_trips,
            "env_steps_per_s": round_trips * n / (t1 - t0), "round_trips_per_s": round_trips / (t1 - t0)}


def ros_inference_observed(n: int, seconds: float, executor: str, layout: str) -> dict:
    """The same loop timed by a listener that receives every EpisodeSummary (this benchmark's
    method until the listener's own cost showed): what listening does to the loop."""
    state = {}

    def until(summaries):
        if summaries and "t0" not in state:
            state["t0"] = summaries[0][0]
        return bool(summaries) and summaries[-1][0] - state["t0"] >= seconds

    summaries = _graph(f"/bench_observed_{n}", {"max_episode_steps": 200, "num_envs": n, "seed": 0,
                                                "executor": executor},
                       {"mode": "eval", "seed": 0, "log_every": 1000000, "executor": executor}, until, layout)
    if len(summaries) < 3:
        raise RuntimeError(f"num_envs {n}: only {len(summaries)} episode summaries arrived")
    t0, t1 = summaries[0][0], summaries[-1][0]
    # every entry of every episode finished inside the window was answered: its actions + the final entry
    entries = sum(m.length + 1 for _, m in summaries[1:])
    return {"num_envs": n, "executor": executor, "layout": layout, "summaries_per_s": (len(summaries) - 1) / (t1 - t0),
            "env_steps_per_s": entries / (t1 - t0), "round_trips_per_s": entries / n / (t1 - t0)}


def ros_training(algorithm: str, episodes: int, params: dict, seed: int, executor: str,
                 layout: str = "processes") -> dict:
    agent_params = {"algorithm": algorithm, "seed": seed, "max_episodes": episodes, "log_every": 1000000,
                    "executor": executor, **params}
    summaries = _graph(f"/bench_{algorithm}", {"max_episode_steps": 200, "seed": seed, "executor": executor},
                       agent_params, lambda s: len(s) >= episodes, layout)
    if len(summaries) < 3:
        raise RuntimeError(f"{algorithm}: only {len(summaries)} episode summaries arrived")
    lengths = [m.length for _, m in summaries][:episodes]
    steps = sum(lengths[1:])                       # the episodes after the first summary
    seconds = summaries[-1][0] - summaries[0][0]
    round_trips = steps + len(lengths) - 1         # + the answered final entry of each episode
    return {"executor": executor, "layout": layout, "episodes": len(lengths), "lengths": lengths,
            "steps": steps, "seconds": seconds,
            "steps_per_s": steps / seconds, "round_trips_per_s": round_trips / seconds}


def in_process(algorithm: str, episodes: int, params: dict, seed: int) -> dict:
    import torch

    from rsrl_agent_node.algorithms import make_agents
    from rsrl_agent_node.algorithms.defaults import DEFAULTS
    from rsrl_agent_node.local_loop import run_episodes
    from rsrl_env_node.vector_env import make_vector_env
    torch.set_num_threads(1)
    # the agent node's critic width (R-AC: 64), so that both sides run the same agent, the same run
    critic_hidden = int(DEFAULTS[algorithm]["critic_hidden"]) or None
    agents = make_agents(algorithm, 4, 2, 16, seed=seed, critic_hidden=critic_hidden,
                         **{k: float(v) for k, v in params.items()})
    env = make_vector_env("CartPole", num_envs=1, max_episode_steps=200, seed=seed, seed_every_episode=True)
    t0 = time.perf_counter()
    records = run_episodes(agents, env, episodes)[0]
    seconds = time.perf_counter() - t0
    steps = sum(r.length for r in records)
    return {"episodes": episodes, "steps": steps, "seconds": seconds, "steps_per_s": steps / seconds,
            "lengths": [r.length for r in records]}


def gym_steps(start_node, steps: int, executor: str = "events") -> float:
    """Steps/s of rsrl_gym's step() (random actions, unseeded resets at episode ends)."""
    import gymnasium as gym
    import numpy as np

    import rsrl_gym  # noqa: F401  (registers rsrl/CartPole-v1)
    env = gym.make("rsrl/CartPole-v1", start_node=start_node, executor=executor, namespace="/bench_gym")
    try:
        actions = np.random.default_rng(0).integers(2, size=steps + 200).tolist()
        env.reset(seed=0)
        for i in range(200 + steps):
            if i == 200:                      # warm-up done
                t0 = time.perf_counter()
            _, _, terminated, truncated, _ = env.step(actions[i])
            if terminated or truncated:
                env.reset()
        return steps / (time.perf_counter() - t0)
    finally:
        env.close()


PPO_SETTINGS = dict(n_steps=256, batch_size=64, n_epochs=10, learning_rate=1e-3, gae_lambda=0.95, gamma=0.98)


def ppo_steps(env_id: str, steps: int, **make_kwargs) -> float:
    """Training steps/s of SB3 PPO (learn(steps), seed 0) on gymnasium.make(env_id)."""
    import gymnasium as gym
    import torch
    from stable_baselines3 import PPO

    import rsrl_gym  # noqa: F401
    torch.set_num_threads(1)
    env = gym.make(env_id, **make_kwargs)
    try:
        model = PPO("MlpPolicy", env, seed=0, device="cpu", verbose=0, **PPO_SETTINGS)
        t0 = time.perf_counter()
        model.learn(steps)
        return steps / (time.perf_counter() - t0)
    finally:
        env.close()


KEY_ONE, KEY_PPO = "one_process_ratio", "ppo_ratio"


def _env_steps_after(n: int, seconds: float, env: str) -> tuple:
    """(env steps, seconds) of one env+agent process (eval, EventsExecutor) stopped by SIGINT
    `seconds` after its start, the steps as its shutdown line says."""
    import re
    import tempfile
    with tempfile.TemporaryFile("w+") as env_log:
        process, _ = _start(f"/bench_diff_{n}", {"max_episode_steps": 1000, "num_envs": n, "seed": 0, "executor": "events",
                                                "env": env},
                            {"mode": "eval", "seed": 0, "log_every": 1000000, "executor": "events", "env": env},
                            "one_process", env_output=env_log)
        start = time.perf_counter()
        try:
            time.sleep(seconds)
            process.send_signal(signal.SIGINT)
            elapsed = time.perf_counter() - start
            process.wait(30)
        finally:
            _stop(process)
        env_log.seek(0)
        found = re.search(r"rsrl_env\]: shutting down after (\d+) steps", env_log.read())
    if found is None:
        raise RuntimeError(f"{env} num_envs {n}: the env did not report its steps")
    return int(found.group(1)), elapsed


def ros_inference_by_difference(n: int, seconds: float, env: str) -> dict:
    """The eval loop's env-steps/s, from two runs stopped `seconds` and 2 x `seconds` after their
    start: (steps_2 - steps_1) / (t_2 - t_1), so start-up and discovery cancel. (The listener of
    ros_inference cannot time a task whose first episodes end within milliseconds: InvertedPendulum
    with fresh weights falls in ~5 steps, before any listener is matched.)"""
    steps_1, t_1 = _env_steps_after(n, seconds, env)
    steps_2, t_2 = _env_steps_after(n, 2 * seconds, env)
    round_trips = steps_2 - steps_1
    return {"num_envs": n, "env": env, "seconds": t_2 - t_1, "round_trips": round_trips,
            "env_steps_per_s": round_trips * n / (t_2 - t_1), "round_trips_per_s": round_trips / (t_2 - t_1)}


def gymnasium_steps(env_id: str, seconds: float) -> float:
    """gymnasium.make(env_id).step() with random actions (resets included), steps/s over `seconds`."""
    import gymnasium as gym
    env = gym.make(env_id)
    env.action_space.seed(0)
    env.reset(seed=0)
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        for _ in range(100):
            _, _, terminated, truncated, _ = env.step(env.action_space.sample())
            if terminated or truncated:
                env.reset()
        steps += 100
    rate = steps / (time.perf_counter() - start)
    env.close()
    return rate


def mujoco_section(args, result) -> None:
    """Part 6: the eval loop over topics on InvertedPendulum next to gymnasium's own step rate
    (each measured right after the other, --repeats times; the medians count)."""
    goals = {1: 0.5, 8: 2.0}
    repeats = []
    for _ in range(args.repeats):
        reference = gymnasium_steps("InvertedPendulum-v5", args.seconds)
        ceiling = ping_pong(1, args.round_trips, "events", "one_process", raw=True)   # any lockstep loop's
        loops = {n: ros_inference_by_difference(n, args.seconds, "InvertedPendulum") for n in goals}
        repeats.append({"gymnasium_steps_per_s": reference, "ping_pong_round_trips_per_s": ceiling,
                        **{f"num_envs_{n}_env_steps_per_s": loop["env_steps_per_s"] for n, loop in loops.items()},
                        **{f"num_envs_{n}_ratio": loop["env_steps_per_s"] / reference for n, loop in loops.items()}})
    summary = {key: median(r[key] for r in repeats) for key in repeats[0]}
    result["mujoco"] = {"repeats": repeats, **summary}
    for n, goal in goals.items():
        result["targets"].append(target(f"ros_loop: InvertedPendulum eval num_envs {n} env-steps/s (one process) vs "
                                        "gymnasium.make('InvertedPendulum-v5').step()", summary[f"num_envs_{n}_ratio"], goal))
        print(f"InvertedPendulum, env+agent in one process (eval, Gaussian policy), num_envs {n}: "
              f"{summary[f'num_envs_{n}_env_steps_per_s']:.0f} env-steps/s = {summary[f'num_envs_{n}_ratio']:.2f} x "
              f"gymnasium's step() ({summary['gymnasium_steps_per_s']:.0f} steps/s; target {goal:g}; each repeat: "
              f"{_listed(r[f'num_envs_{n}_ratio'] for r in repeats)}; medians of {args.repeats})", flush=True)
    print(f"  the ceiling of a lockstep loop over DDS here: an EventsExecutor ping-pong of CDR bytes in one process, "
          f"{summary['ping_pong_round_trips_per_s']:.0f} round trips/s = "
          f"{summary['ping_pong_round_trips_per_s'] / summary['gymnasium_steps_per_s']:.2f} x gymnasium's step()", flush=True)


def _listed(values) -> str:
    return ", ".join(f"{v:.2f}" for v in values)


def gym_section(args, result) -> None:
    """Part 4: rsrl_gym next to the ping-pong, and SB3 PPO through rsrl_gym next to PPO on gymnasium."""
    repeats = []
    for _ in range(args.repeats):
        reference = ping_pong(1, args.round_trips, "single", "processes")
        one = gym_steps(True, args.round_trips)
        two = gym_steps("process", args.round_trips)
        ppo_gym = ppo_steps("CartPole-v1", args.ppo_steps)
        ppo_ros = ppo_steps("rsrl/CartPole-v1", args.ppo_steps, start_node=True, namespace="/bench_ppo")
        repeats.append({"ping_pong_round_trips_per_s": reference, "one_process_steps_per_s": one,
                        "two_processes_steps_per_s": two, "ppo_gymnasium_steps_per_s": ppo_gym,
                        "ppo_rsrl_gym_steps_per_s": ppo_ros, "one_process_ratio": one / reference,
                        "two_processes_ratio": two / reference, "ppo_ratio": ppo_ros / ppo_gym})
    summary = {key: median(r[key] for r in repeats) for key in repeats[0]}
    result["gym"] = {"repeats": repeats, **summary, "ppo_steps": args.ppo_steps}
    result["targets"].append(target("ros_loop: rsrl_gym step, one process vs two-process ping-pong",
                                    summary["one_process_ratio"], 0.8))
    result["targets"].append(target("ros_loop: SB3 PPO through rsrl_gym vs on gymnasium.make('CartPole-v1')",
                                    summary["ppo_ratio"], 0.5))
    print(f"rsrl_gym step (medians of {args.repeats}): one process {summary['one_process_steps_per_s']:.0f} steps/s = "
          f"{summary['one_process_ratio']:.2f} x the two-process ping-pong ({summary['ping_pong_round_trips_per_s']:.0f} "
          f"round trips/s; target 0.8; each repeat: {_listed(r[KEY_ONE] for r in repeats)}); "
          f"two processes {summary['two_processes_steps_per_s']:.0f} steps/s = {summary['two_processes_ratio']:.2f} x",
          flush=True)
    print(f"SB3 PPO ({args.ppo_steps} steps): {summary['ppo_rsrl_gym_steps_per_s']:.0f} steps/s through rsrl_gym, "
          f"{summary['ppo_gymnasium_steps_per_s']:.0f} on gymnasium.make('CartPole-v1') = {summary['ppo_ratio']:.2f} x "
          f"(target 0.5; each repeat: {_listed(r[KEY_PPO] for r in repeats)})", flush=True)


def target(name, ratio, goal):
    return {"name": name, "ratio": ratio, "target": goal, "met": bool(ratio >= goal)}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--episodes", type=int, default=100, help="training episodes per algorithm over topics")
    parser.add_argument("--seconds", type=float, default=6.0, help="timed window of each inference loop")
    parser.add_argument("--round-trips", type=int, default=3000)
    parser.add_argument("--sizes", type=int, nargs="*", default=list(SIZES))
    parser.add_argument("--executors", nargs="+", default=["single", "events"], choices=EXECUTORS,
                        help="the nodes' `executor` parameter values to measure the graph with")
    parser.add_argument("--layouts", nargs="+", default=list(LAYOUTS), choices=LAYOUTS,
                        help="processes: env_node and agent_node as two processes; one_process: both in "
                             "`rsrl_bringup env_agent`")
    parser.add_argument("--repeats", type=int, default=3,
                        help="measure each figure and its reference this many times, close together; medians count")
    parser.add_argument("--no-training", action="store_true")
    parser.add_argument("--json", default=str(REPO / "bench" / "out" / "ros_loop.json"))
    parser.add_argument("--no-probes", action="store_true", help="skip the cold-start and awake-CPU probes")
    parser.add_argument("--gym", action="store_true", help="measure only part 4 (rsrl_gym and SB3 PPO over it)")
    parser.add_argument("--mujoco", action="store_true", help="measure only part 6 (InvertedPendulum over topics)")
    parser.add_argument("--ppo-steps", type=int, default=4096, help="PPO training steps per measurement (--gym)")
    parser.add_argument("--pong", choices=EXECUTORS, help=argparse.SUPPRESS)
    parser.add_argument("--raw", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.pong:
        pong(args.pong, args.raw)
        return 0
    result = {"machine_note": "2 shared cores; figures vary with load, ratios are the point",
              "ping_pong": {}, "inference": {}, "targets": []}
    if args.gym:
        gym_section(args, result)
        args.sizes, args.no_training, args.no_probes = [], True, True
    if args.mujoco:
        mujoco_section(args, result)
        args.sizes, args.no_training, args.no_probes = [], True, True
    goals = {1: 1.0, 8: 6.0, 64: 40.0}
    # The speed of these virtual CPUs drifts by tens of percent within minutes, so a figure and its
    # reference are measured close together, --repeats times, and the median of the ratios counts.
    for n in args.sizes:
        trips = args.round_trips if n < 64 else args.round_trips // 2
        repeats = []
        for _ in range(args.repeats):
            pp = {(kind, layout): ping_pong(n, trips, kind, layout) for layout in LAYOUTS for kind in EXECUTORS}
            # the ceiling of the nodes as they are: events, CDR bytes both ways (rsrl_common.cdr)
            pp.update({("events_raw", layout): ping_pong(n, trips, "events", layout, raw=True) for layout in LAYOUTS})
            loops = {(executor, layout): ros_inference(n, args.seconds, executor, layout)
                     for layout in args.layouts for executor in args.executors}
            repeats.append((pp, loops))
        pp_median = {key: median(pp[key] for pp, _ in repeats) for key in repeats[0][0]}
        result["ping_pong"][str(n)] = {f"{kind}_round_trips_per_s" if layout == "processes"
                                       else f"{kind}_{layout}_round_trips_per_s": v
                                       for (kind, layout), v in pp_median.items()}
        print(f"num_envs {n:3d}: ping-pong {pp_median['single', 'processes']:6.0f} round trips/s "
              f"(SingleThreadedExecutor, the reference), {pp_median['events', 'processes']:6.0f} (EventsExecutor); "
              f"in one process {pp_median['single', 'one_process']:6.0f} and {pp_median['events', 'one_process']:6.0f} "
              f"(medians of {args.repeats}); EventsExecutor, CDR bytes both ways: {pp_median['events_raw', 'processes']:6.0f} "
              f"between two processes, {pp_median['events_raw', 'one_process']:6.0f} in one", flush=True)
        for layout in args.layouts:
            for executor in args.executors:
                runs = [loops[executor, layout] for _, loops in repeats]
                ratios = [run["env_steps_per_s"] / pp["single", "processes"] for run, (pp, _) in zip(runs, repeats)]
                inf = {"num_envs": n, "executor": executor, "layout": layout, "runs": runs,
                       "round_trips_per_s": median(r["round_trips_per_s"] for r in runs),
                       "env_steps_per_s": median(r["env_steps_per_s"] for r in runs),
                       "ratios_to_ping_pong": ratios, "ratio_to_ping_pong": median(ratios),
                       "ratio_to_events_ping_pong": median(
                           r["env_steps_per_s"] / pp["events", "processes"] for r, (pp, _) in zip(runs, repeats)),
                       "ratio_to_same_layout_ping_pong": median(
                           r["env_steps_per_s"] / pp[executor, layout] for r, (pp, _) in zip(runs, repeats)),
                       "ratio_to_same_layout_raw_ping_pong": median(
                           r["env_steps_per_s"] / pp["events_raw", layout] for r, (pp, _) in zip(runs, repeats))}
                result["inference"][f"{n}_{executor}" + ("" if layout == "processes" else f"_{layout}")] = inf
                goal = goals.get(n, 0.8 * n)
                label = "round trips" if n == 1 else "env-steps"
                result["targets"].append(target(
                    f"ros_loop: eval num_envs {n} {label}/s vs ping-pong (nodes: {executor}, {LAYOUT_NAMES[layout]})",
                    inf["ratio_to_ping_pong"], goal))
                print(f"  env+agent (eval, executor {executor}, {LAYOUT_NAMES[layout]}): "
                      f"{inf['round_trips_per_s']:6.0f} round trips/s = {inf['env_steps_per_s']:7.0f} env-steps/s = "
                      f"{inf['ratio_to_ping_pong']:.2f} x ping-pong (target {goal:g}; each repeat: "
                      f"{', '.join(f'{r:.2f}' for r in ratios)}); {inf['ratio_to_events_ping_pong']:.2f} x the "
                      f"EventsExecutor ping-pong; {inf['ratio_to_same_layout_ping_pong']:.2f} x the ping-pong of the "
                      f"same executor and layout; {inf['ratio_to_same_layout_raw_ping_pong']:.2f} x the same layout's "
                      f"EventsExecutor ping-pong of CDR bytes", flush=True)
    if not args.no_training:
        for algorithm, params in CONFIGS.items():
            repeats = []
            for _ in range(args.repeats):
                pp1 = ping_pong(1, args.round_trips)
                # each run over topics has its own in-process reference, measured right before it
                over = {(executor, layout): (in_process(algorithm, args.episodes, params, seed=0),
                                             ros_training(algorithm, args.episodes, params, seed=0,
                                                          executor=executor, layout=layout))
                        for layout in args.layouts for executor in args.executors}
                repeats.append((pp1, over))
            locals_ = [local for _, over in repeats for local, _ in over.values()]
            result[algorithm] = {"in_process": {"runs": locals_,
                                                "steps_per_s": median(local["steps_per_s"] for local in locals_)},
                                 "ping_pong_round_trips_per_s": median(pp1 for pp1, _ in repeats)}
            for layout in args.layouts:
                for executor in args.executors:
                    pairs = [over[executor, layout] for _, over in repeats]
                    runs = [run for _, run in pairs]
                    to_local = [run["steps_per_s"] / local["steps_per_s"] for local, run in pairs]
                    to_pp = [run["steps_per_s"] / pp1 for run, (pp1, _) in zip(runs, repeats)]
                    # the same seeds, hyperparameters and critic: the same episodes, step for step
                    same = all(run["lengths"] == local["lengths"] for local, run in pairs)
                    over_topics = {"executor": executor, "layout": layout, "runs": runs,
                                   "in_process_steps_per_s": [local["steps_per_s"] for local, _ in pairs],
                                   "steps_per_s": median(r["steps_per_s"] for r in runs),
                                   "ratio_to_in_process": median(to_local), "ratios_to_in_process": to_local,
                                   "ratio_to_ping_pong": median(to_pp), "ratios_to_ping_pong": to_pp,
                                   "same_run_as_in_process": same}
                    result[algorithm][f"over_topics_{executor}" + ("" if layout == "processes" else f"_{layout}")] \
                        = over_topics
                    if algorithm == "r_reinforce":
                        name, ratios, goal = "training topics vs ping-pong", to_pp, 0.8
                    else:
                        name, ratios, goal = "training topics vs in-process", to_local, 0.5
                    result["targets"].append(target(
                        f"ros_loop: {algorithm} {name} (nodes: {executor}, {LAYOUT_NAMES[layout]})", median(ratios), goal))
                    print(f"{algorithm:12s} training over topics (executor {executor}, {LAYOUT_NAMES[layout]}): "
                          f"{over_topics['steps_per_s']:.0f} steps/s = {over_topics['ratio_to_ping_pong']:.2f} x "
                          f"ping-pong; in-process: {median(over_topics['in_process_steps_per_s']):.0f} steps/s "
                          f"(topics / in-process = {over_topics['ratio_to_in_process']:.3f}); target: {name} >= "
                          f"{goal:g} (each repeat: {', '.join(f'{r:.2f}' for r in ratios)}); the same episodes as "
                          f"in-process: {'yes' if same else 'NO'}", flush=True)
    if not args.no_probes:
        observed = ros_inference_observed(64, args.seconds, "events", "one_process")
        as_is = result["inference"].get("64_events_one_process", {}).get("env_steps_per_s")
        result["listened_to"] = observed
        print(f"listened to (num_envs 64, events, one process; a listener receives all "
              f"{observed['summaries_per_s']:.0f} EpisodeSummary messages/s): {observed['env_steps_per_s']:.0f} env-steps/s"
              + (f" = {observed['env_steps_per_s'] / as_is:.2f} x the same loop unobserved" if as_is else ""), flush=True)
        result["cold_probe_us"] = cold_probe()
        spinners = keep_cpus_awake()
        try:
            pp = ping_pong(1, args.round_trips, "events")
            inf = ros_inference(1, args.seconds, "events")
        finally:
            for p in spinners:
                _stop(p)
        result["cpus_kept_awake"] = {"events_ping_pong_round_trips_per_s": pp, "eval_num_envs_1": inf}
        as_is = result["inference"].get("1_events", {}).get("round_trips_per_s")
        print(f"CPUs kept awake (a nice-19 busy loop per CPU): EventsExecutor ping-pong {pp:.0f} round trips/s; "
              f"env+agent (eval, num_envs 1, events) {inf['round_trips_per_s']:.0f} round trips/s"
              + (f" = {inf['round_trips_per_s'] / as_is:.2f} x the same loop as is" if as_is else ""), flush=True)
    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
