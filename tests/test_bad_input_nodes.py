"""Random and malformed input for the agent and eval nodes (the env node's is in test_bad_input.py).

- parameter fuzz: a few hundred random set_parameters calls on every parameter of agent_node and
  of eval_node, judged by rules written here from the nodes' documented descriptors (ranges,
  choices, read-only / fixed-while-running), not from their code: the node stays up, a refusal
  has a reason and leaves the value unchanged, an accepted value is applied;
- EnvStep flood: bytes that are no EnvStep, then a few thousand random and malformed messages (arrays of different lengths,
  NaN/inf, wrong observation_size, empty, another env's frame_id, repeated env_ids, random and
  extreme episode/step ids, a duplicate flood), then planted episodes with one corrupted step:
  the agent stays up, answers only with valid actions, never summarises a corrupted episode, and
  afterwards trains on a real env node's clean episodes (nothing was learnt from the flood);
- files: a corrupt newest checkpoint makes the agent node exit with a clear CheckpointError
  message; an empty / magic-only / garbage-after-magic bag is refused by `rsrl replay` in one
  line (missing, text and foreign files are in test_replay.py; risk metrics given NaN/empty and
  corrupt checkpoints at the core level are in test_risk_metrics.py / test_algorithms.py);
  every torch.load under src/ passes weights_only=True.
Runtime: about 60-80 s on 2 shared cores (three node start-ups with torch).
"""
from __future__ import annotations

import ast
import io
import math
import random
import re
import subprocess
import sys
import threading
import tokenize

import numpy as np
import pytest
from fuzz_support import finite_in, fuzz_parameters
from ros_support import REPO, spinning_node, start_node, wait_for

pytestmark = pytest.mark.ros


def _list_parameters(node, target):
    from rclpy.parameter_client import AsyncParameterClient
    client = AsyncParameterClient(node, target)
    assert client.wait_for_services(timeout_sec=30), f"no parameter services on {target}"
    future = client.list_parameters()
    wait_for(future.done, 10, f"list the parameters of {target}")
    return set(future.result().result.names)


# rclpy's own parameters, not the node's documented ones
RCLPY_PARAMETERS = {"use_sim_time", "start_type_description_service"}


# --- agent_node: rules from its descriptors --------------------------------------------------
AGENT_FIXED = ["algorithm", "beta", "gamma", "lr_actor", "lr_critic", "weight_form", "hidden", "critic_hidden", "seed", "env",
               "checkpoint", "checkpoint_dir", "max_episodes", "executor", "tensorboard_dir"]   # "Fixed while the node runs (read-only)."
AGENT_INTS = {"checkpoint_every": (0, 1_000_000), "keep_checkpoints": (1, 1_000_000),
              "log_every": (1, 1_000_000), "metrics_every": (0, 1_000_000)}
AGENT_CHOICES = {"mode": ("train", "eval"), "after_training": ("exit", "eval")}


def _int_in(value, low, high):
    if isinstance(value, bool) or not isinstance(value, int):
        return None
    return value if low <= value <= high else None


def _agent_rules(name, value, current):
    if name in AGENT_FIXED:
        return None
    if name in AGENT_INTS:
        return _int_in(value, *AGENT_INTS[name])
    if name in AGENT_CHOICES:
        return value if isinstance(value, str) and value in AGENT_CHOICES[name] else None
    if name == "greedy":
        return value if isinstance(value, bool) else None
    raise AssertionError(name)


def test_agent_node_parameter_fuzz(tmp_path):
    agent = start_node("rsrl_agent_node", "agent_node", tmp_path, ros_args=["-r", "__ns:=/afuzz"])
    names = AGENT_FIXED + list(AGENT_INTS) + list(AGENT_CHOICES) + ["greedy"]
    try:
        with spinning_node("agent_fuzzer") as node:
            declared = _list_parameters(node, "/afuzz/rsrl_agent")
            assert declared - RCLPY_PARAMETERS == set(names), declared
            # the runtime-changeable ones drawn 4x as often: random values rarely fit them
            mutable = [n for n in names if n not in AGENT_FIXED]
            accepted, refused = fuzz_parameters(node, "/afuzz/rsrl_agent", AGENT_FIXED + mutable * 4,
                                                _agent_rules, count=300, seed=7)
            assert agent.alive(), agent.output[-2000:]
    finally:
        code = agent.interrupt()
    assert code == 0, agent.output[-3000:]
    assert accepted > 10 and refused > 100, (accepted, refused)
    assert "Traceback" not in agent.output


# --- eval_node: rules from its descriptors ---------------------------------------------------
ROS_NAME = re.compile(r"/?[A-Za-z_][A-Za-z0-9_]*(/[A-Za-z_][A-Za-z0-9_]*)*/?")
MAX_SERVICE_NAME = 255 - 8   # rmw's topic/service name length limit


def _double_array(value):
    """The double list a DOUBLE_ARRAY parameter holds for value (integers taken as the same
    numbers, as `ros2 param set x "[1, 2]"` sends them), or None if it is no numeric list."""
    if not isinstance(value, list) or not value:
        return None   # an empty Python list goes out as a BYTE_ARRAY: another type
    if all(isinstance(v, float) for v in value):
        return list(value)
    if all(isinstance(v, int) and not isinstance(v, bool) for v in value):
        return [float(v) for v in value]
    return None


def _eval_rules(name, value, current):
    if name in ("bag_dir", "sweep_autostart", "max_bag_episodes", "max_bag_size_mb", "executor"):   # read-only
        return None
    if name == "alphas":   # "each in (0, 1]", at least one level
        values = _double_array(value)
        ok = values is not None and all(math.isfinite(a) and 0.0 < a <= 1.0 for a in values)
        return values if ok else None
    if name == "sweep_pole_lengths":   # "positive, no length twice"
        values = _double_array(value)
        ok = (values is not None and all(math.isfinite(v) and v > 0 for v in values)
              and len(set(values)) == len(values))
        return values if ok else None
    if name == "sweep_values":   # "finite, no value twice" (twice: the same report row, LENGTH_DECIMALS)
        from rsrl_eval_node.sweep_plan import LENGTH_DECIMALS
        values = _double_array(value)
        ok = (values is not None and all(math.isfinite(v) for v in values)
              and len({round(v, LENGTH_DECIMALS) for v in values}) == len(values))
        return values if ok else None
    if name == "sweep_parameter":   # a physical parameter of some env kind (env_spec)
        from rsrl_common.env_spec import ALL_ENV_SPECS
        known = {p for spec in ALL_ENV_SPECS.values() for p in spec.parameter_names}
        return value if isinstance(value, str) and value in known else None
    if name == "report_period":
        return finite_in(value, 0.05, 3600.0)
    if name == "env_timeout":
        return finite_in(value, 0.1, 3600.0)
    if name == "sweep_episodes":
        return _int_in(value, 1, 10_000_000)
    if name == "env_node":   # a ROS node name whose set_parameters service name is valid
        if not isinstance(value, str) or not ROS_NAME.fullmatch(value):
            return None
        return value if len("/" + value.strip("/") + "/set_parameters") <= MAX_SERVICE_NAME else None
    if name in ("exit_when_done", "restore_pole_length"):
        return value if isinstance(value, bool) else None
    if name == "sweep_seed":
        return _int_in(value, 0, 2**31 - 1)
    if name == "drain_timeout":
        return finite_in(value, 0.0, 600.0)
    raise AssertionError(name)


def test_eval_node_parameter_fuzz(tmp_path):
    names = ["bag_dir", "alphas", "report_period", "sweep_pole_lengths", "sweep_episodes",
             "env_node", "env_timeout", "sweep_autostart", "exit_when_done", "max_bag_episodes",
             "max_bag_size_mb", "executor", "sweep_seed", "restore_pole_length", "drain_timeout",
             "sweep_parameter", "sweep_values"]
    ev = start_node("rsrl_eval_node", "eval_node", tmp_path,
                    ros_args=["-p", f"bag_dir:={tmp_path / 'bags'}"])
    try:
        with spinning_node("eval_fuzzer") as node:
            assert _list_parameters(node, "/rsrl_eval") - RCLPY_PARAMETERS == set(names)
            accepted, refused = fuzz_parameters(node, "/rsrl_eval", names, _eval_rules,
                                                count=300, seed=11)
            # a sweep started with whatever the fuzz left in place answers instead of crashing
            from std_srvs.srv import Trigger
            client = node.create_client(Trigger, "eval/start_sweep")
            assert client.wait_for_service(timeout_sec=10)
            future = client.call_async(Trigger.Request())
            wait_for(future.done, 10, "the start_sweep answer", process=ev)
            assert future.result().message
            assert ev.alive(), ev.output[-2000:]
    finally:
        code = ev.interrupt()
    assert code == 0, ev.output[-3000:]
    assert accepted > 20 and refused > 150, (accepted, refused)
    assert "Traceback" not in ev.output


# --- EnvStep flood to the agent --------------------------------------------------------------
class Harness:
    """The test plays the env: publishes EnvStep, collects actions and summaries."""

    def __init__(self, node, ns):
        from rsrl_common.topics import ACTION, ENV_STEP, EPISODE_SUMMARY, STREAM_QOS
        from rsrl_msgs.msg import Action, EnvStep, EpisodeSummary
        self.EnvStep = EnvStep
        self.lock = threading.Lock()
        self.answers: dict[tuple, list] = {}
        self.summaries = []
        self.publisher = node.create_publisher(EnvStep, f"{ns}/{ENV_STEP}", STREAM_QOS)
        node.create_subscription(Action, f"{ns}/{ACTION}", self._on_action, STREAM_QOS)
        node.create_subscription(EpisodeSummary, f"{ns}/{EPISODE_SUMMARY}", self._on_summary, STREAM_QOS)

    def _on_action(self, msg):
        with self.lock:
            for key in zip(msg.env_id, msg.episode, msg.step, msg.action):
                self.answers.setdefault(key[:3], []).append(int(key[3]))

    def _on_summary(self, msg):
        with self.lock:
            self.summaries.append(msg)

    def answered(self, episode, step, env_id=0):
        with self.lock:
            return list(self.answers.get((env_id, episode, step), []))

    def summary_snapshot(self):
        with self.lock:
            return list(self.summaries)

    def message(self, episode, step, *, reward=None, terminated=False, truncated=False,
                observation=None, n=1, frame_id="CartPole", observation_size=4):
        msg = self.EnvStep()
        msg.header.frame_id = frame_id
        msg.env_id = list(range(n))
        msg.episode = [episode] * n
        msg.step = [step] * n
        msg.observation_size = observation_size
        obs = [0.01 * (step % 100), 0.0, 0.02, 0.0] * n if observation is None else observation
        msg.observation = [float(v) for v in obs]
        r = (0.0 if step == 0 else 1.0) if reward is None else reward
        msg.reward = [float(r)] * n
        msg.terminated = [terminated] * n
        msg.truncated = [truncated] * n
        msg.pole_length = [0.5] * n
        return msg

    def send(self, msg, process, answered=True):
        """Publish; wait for the agent's answer to it if `answered`."""
        key = (msg.env_id[0], msg.episode[0], msg.step[0]) if len(msg.env_id) else None
        before = len(self.answered(*key[1:], env_id=key[0])) if key else 0
        self.publisher.publish(msg)
        if answered:
            wait_for(lambda: len(self.answered(key[1], key[2], key[0])) > before, 20,
                     f"the answer to {key}", process=process)


EPISODES_A = (5_000, 9_999)            # random step-0 entries take their episode ids from here
EPISODES_B = (10_000, 2**32 - 1)       # random mid-episode entries from here: never a chain


def random_env_step(h: Harness, rng: random.Random):
    """One random EnvStep: mostly malformed; well-formed ones can never form a complete episode."""
    kind = rng.choice(["lengths", "nan_obs", "nan_reward", "obs_size", "obs_len", "empty", "frame",
                       "dup_env", "multi_env", "mid_episode", "mid_episode", "step0", "huge_obs"])
    special = [float("nan"), float("inf"), float("-inf")]
    episode, step = rng.randint(*EPISODES_B), rng.randint(1, 2**32 - 1)
    done = rng.random() < 0.3
    flags = dict(terminated=done and rng.random() < 0.5, truncated=done and rng.random() < 0.5)
    if kind == "lengths":
        msg = h.message(episode, step, n=rng.randint(1, 3), **flags)
        field = rng.choice(["episode", "step", "reward", "terminated", "truncated", "pole_length"])
        value = list(getattr(msg, field))
        setattr(msg, field, value + value[:1] if rng.random() < 0.5 or len(value) < 2 else value[:-1])
        return msg
    if kind == "nan_obs":
        obs = [rng.uniform(-1, 1) for _ in range(4)]
        obs[rng.randrange(4)] = rng.choice(special)
        return h.message(rng.choice([episode, rng.randint(*EPISODES_A)]), rng.choice([0, step]),
                         observation=obs, **flags)
    if kind == "nan_reward":
        return h.message(episode, step, reward=rng.choice(special), **flags)
    if kind == "obs_size":
        size = rng.choice([0, 1, 3, 6, 2**32 - 1])
        return h.message(episode, step, observation_size=size,
                         observation=[0.0] * (size if size < 100 else 4), **flags)
    if kind == "obs_len":
        return h.message(episode, step, observation=[0.0] * rng.choice([0, 3, 5, 8]), **flags)
    if kind == "empty":
        msg = h.message(episode, step)
        msg.env_id = msg.episode = msg.step = []
        msg.observation = msg.reward = msg.pole_length = []
        msg.terminated = msg.truncated = []
        return msg
    if kind == "frame":
        return h.message(episode, rng.choice([0, step]), frame_id=rng.choice(["Acrobot", "x", "CartPol"]))
    if kind == "dup_env":
        msg = h.message(episode, step, n=2)
        msg.env_id = [0, 0]
        return msg
    if kind == "multi_env":   # well-formed, but training needs num_envs = 1: refused
        return h.message(rng.randint(*EPISODES_A), 0, n=rng.randint(2, 5))
    if kind == "step0":       # well-formed: synchronises the agent, the next random entry breaks it
        return h.message(rng.randint(*EPISODES_A), 0,
                         observation=[rng.uniform(-0.05, 0.05) for _ in range(4)])
    if kind == "huge_obs":    # finite but absurd, on unsynchronised entries only (answered frozen)
        return h.message(episode, step, observation=[rng.choice([1e300, -1e300, 1e30]) for _ in range(4)],
                         **flags)
    return h.message(episode, step, observation=[rng.uniform(-3, 3) for _ in range(4)], **flags)


def test_agent_survives_an_env_step_flood_and_still_trains(tmp_path):
    from rclpy.serialization import serialize_message

    from rsrl_agent_node.algorithms import latest_checkpoint, load
    ns, ckpt = "/flood", tmp_path / "ckpt"
    agent = start_node("rsrl_agent_node", "agent_node", tmp_path, ros_args=[
        "-p", "algorithm:=r_reinforce", "-p", "beta:=-0.1", "-p", f"checkpoint_dir:={ckpt}",
        "-p", "checkpoint_every:=0", "-r", f"__ns:={ns}"])
    env = None
    rng = random.Random(5)
    try:
        with spinning_node("flooder") as node:
            h = Harness(node, ns)
            wait_for(lambda: "listening on" in agent.output, 60, "the agent to start", process=agent)
            wait_for(lambda: h.publisher.get_subscription_count() > 0, 30, "the agent to subscribe",
                     process=agent)
            # bytes that are no EnvStep (the agent reads steps as CDR bytes, rsrl_common.cdr)
            cut = serialize_message(h.message(0, 0))[:-20]
            for junk in (cut, b"\x01\x00\x00\x00" + bytes(80), b"\x00\x01\x00\x00\x05"):
                h.publisher.publish(junk)
            wait_for(lambda: "dropped an env step that does not decode" in agent.output, 20,
                     "the log of an EnvStep that does not decode", process=agent)
            # in bursts the queues hold (a faster flood only loses messages on the way); a burst
            # has been worked through once an entry sent after it is answered
            for burst in range(12):
                for _ in range(250):
                    h.publisher.publish(random_env_step(h, rng))
                h.send(h.message(4_000_000_000, 7 + burst), agent)
            assert agent.alive(), agent.output[-3000:]
            assert h.summary_snapshot() == [], "a summary came out of random / malformed input"

            # planted episodes, each with one corrupted step: no summary for any of them
            E = 100
            for t in range(2):
                h.send(h.message(E, t), agent)
            h.send(h.message(E, 2, observation=[0.0, float("nan"), 0.0, 0.0]), agent, answered=False)
            h.send(h.message(E, 3), agent)                                 # gap -> abandoned
            h.send(h.message(E, 4, terminated=True), agent)
            for t in range(2):
                h.send(h.message(E + 1, t), agent)
            h.send(h.message(E + 1, 2, observation=[0.0] * 5), agent, answered=False)
            h.send(h.message(E + 1, 3, truncated=True), agent)
            for t in range(2):
                h.send(h.message(E + 2, t), agent)
            h.send(h.message(E + 2, 2, terminated=True, reward=float("inf")), agent, answered=False)
            # the env's next episode: a restart of the unfinished one, which is abandoned
            h.send(h.message(E + 3, 0), agent)
            h.send(h.message(E + 3, 1, terminated=True), agent)           # clean: summarised
            # duplicate flood (a stuck resend): the same action every time, then a clean ending
            first = None
            for _ in range(500):
                h.publisher.publish(h.message(E + 4, 0))
            h.send(h.message(E + 4, 1), agent)
            h.send(h.message(E + 4, 2, truncated=True), agent)
            first = h.answered(E + 4, 0)
            assert len(set(first)) == 1 and len(first) > 100, first[:5]

            planted = h.summary_snapshot()
            assert [(s.episode, s.length, s.episode_return, s.training_episodes) for s in planted] == [
                (E + 3, 1, 1.0, 1), (E + 4, 2, 2.0, 2)], planted
            with h.lock:
                actions = {a for answers in h.answers.values() for a in answers}
            assert actions <= {0, 1}, actions   # CartPole has two actions, whatever came in

            # a real env node in the same namespace: its clean episodes are learnt from
            env = start_node("rsrl_env_node", "env_node", tmp_path, ros_args=[
                "-p", "max_episode_steps:=30", "-p", "seed:=3", "-r", f"__ns:={ns}"])
            wait_for(lambda: len(h.summary_snapshot()) >= len(planted) + 3, 60,
                     "three episodes from the real env node", process=agent)
            real = h.summary_snapshot()[len(planted):]
            assert [s.episode for s in real[:3]] == [0, 1, 2]
            assert [s.training_episodes for s in real[:3]] == [3, 4, 5]
            for s in real:
                assert s.episode_return == s.length and math.isfinite(s.discounted_return)
    finally:
        if env is not None:
            env.interrupt()
        code = agent.interrupt()
    assert code == 0, agent.output[-3000:]
    out = agent.output
    assert "Traceback" not in out
    shutdown = re.search(r"shutting down: .*", out).group(0)
    malformed = int(re.search(r"malformed messages: (\d+)", shutdown).group(1))
    assert malformed > 1500, shutdown   # ~2/3 of the 3000 are malformed
    assert "'restart'" in shutdown.split("abandoned episodes")[1], shutdown
    saved = load(latest_checkpoint(ckpt))
    n = int(saved.episodes_completed[0])
    assert n >= 5
    # R-REINFORCE learns once per completed episode: nothing was learnt from the flood
    assert int(saved.updates_done[0]) == n
    assert all(np.isfinite(p).all() for p in (saved.actor.flat.detach().numpy(),))


# --- files: checkpoints, bags, torch.load ----------------------------------------------------
def test_agent_node_refuses_a_corrupt_checkpoint_with_a_clear_message(tmp_path):
    from rsrl_agent_node.algorithms import make_agents, save
    ckpt = tmp_path / "ckpt"
    good = save(make_agents("r_reinforce", 4, 2, 16, beta=0.0, seed=0), ckpt / "agent_000000001.pt")
    data = good.read_bytes()
    (ckpt / "agent_000000002.pt").write_bytes(data[: len(data) // 3])   # newest: truncated
    agent = start_node("rsrl_agent_node", "agent_node", tmp_path,
                       ros_args=["-p", f"checkpoint_dir:={ckpt}", "-r", "__ns:=/corrupt"])
    wait_for(lambda: agent.popen.poll() is not None, 60, "the agent to refuse the checkpoint")
    assert agent.popen.returncode != 0
    out = agent.output
    assert "cannot load checkpoint" in out and "truncated or corrupt" in out and "agent_000000002.pt" in out, out
    assert "Traceback" not in out


@pytest.mark.parametrize("content", [b"", b"\x89MCAP0\r\n", b"\x89MCAP0\r\n" + bytes(range(256)) * 8],
                         ids=["empty", "magic_only", "garbage_after_magic"])
def test_replay_refuses_a_corrupt_bag_in_one_line(tmp_path, content):
    path = tmp_path / "bad.mcap"
    path.write_bytes(content)
    result = subprocess.run([sys.executable, "-m", "rsrl_bringup.cli", "replay", str(path), "-o",
                             str(tmp_path / "out.rrd")], capture_output=True, text=True, timeout=120,
                            cwd=REPO)
    lines = result.stderr.strip().splitlines()
    assert result.returncode == 2, result.stderr[-2000:]
    assert len(lines) == 1 and lines[0].startswith("rsrl replay: error:") and "bad.mcap" in lines[0], lines
    assert "Traceback" not in result.stderr
    assert not (tmp_path / "out.rrd").exists()


def test_every_torch_load_in_src_is_weights_only():
    calls = []
    for path in sorted((REPO / "src").rglob("*.py")):
        text = path.read_text()
        tree = ast.parse(text, filename=str(path))
        for node in ast.walk(tree):
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr == "load" \
                    and isinstance(node.func.value, ast.Name) and node.func.value.id == "torch":
                kw = {k.arg: k.value for k in node.keywords}
                ok = isinstance(kw.get("weights_only"), ast.Constant) and kw["weights_only"].value is True
                calls.append((f"{path.relative_to(REPO)}:{node.lineno}", ok))
        # no other spelling of it (from torch import load, getattr(torch, "load"), torch.serialization.load)
        assert not re.search(r"from\s+torch(\.serialization)?\s+import\s+[^\n]*\bload\b|serialization\.load\b|"
                             r"getattr\(\s*torch", text), path
        # every `torch . load` in the code (not in strings or comments) is a call the AST saw
        names = [t.string for t in tokenize.generate_tokens(io.StringIO(text).readline)
                 if t.type in (tokenize.NAME, tokenize.OP)]
        spelled = sum(1 for i in range(len(names) - 2) if names[i:i + 3] == ["torch", ".", "load"])
        assert spelled == sum(1 for c, _ in calls if c.startswith(str(path.relative_to(REPO)) + ":")), path
    assert calls, "no torch.load found at all: is the search right?"
    assert all(ok for _, ok in calls), [c for c, ok in calls if not ok]
