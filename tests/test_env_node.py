"""env_node over real DDS, in its own process, driven by a test node acting as the agent."""
from __future__ import annotations

import math
import threading

import numpy as np
import pytest
from ros_support import spinning_node, start_node, wait_for

pytestmark = pytest.mark.ros


class ScriptedAgent:
    """Records every EnvStep and answers with actions from a script (or holds back)."""

    def __init__(self, node, choose=None, namespace_topics=("env/step", "agent/action")):
        from rsrl_common.topics import STREAM_QOS
        from rsrl_msgs.msg import Action, EnvStep

        self.node = node
        self.choose = choose  # (episode, step) -> action, or None to not answer
        self.steps = []
        self.lock = threading.Lock()
        self.paused = threading.Event()  # set: receive but do not answer
        self.publisher = node.create_publisher(Action, namespace_topics[1], STREAM_QOS)
        node.create_subscription(EnvStep, namespace_topics[0], self.on_step, STREAM_QOS)

    def on_step(self, msg):
        with self.lock:
            self.steps.append(msg)
        if self.choose is None or self.paused.is_set():
            return
        episode, step = int(msg.episode[0]), int(msg.step[0])
        self.send(episode, step, self.choose(episode, step))

    def send(self, episode, step, action, env_id=0):
        from rsrl_msgs.msg import Action

        msg = Action()
        msg.env_id, msg.episode, msg.step, msg.action = [env_id], [episode], [step], [int(action)]
        self.publisher.publish(msg)

    def unique_steps(self):
        """(episode, step) -> first message; the env resends unanswered steps."""
        with self.lock:
            seen = {}
            for m in self.steps:
                seen.setdefault((int(m.episode[0]), int(m.step[0])), m)
            return seen

    def count(self):
        with self.lock:
            return len(self.steps)


def _action_script(episode, step):
    return (episode * 7 + step * 3 + step // 5) % 2


def test_seeded_episodes_over_dds_equal_the_core(tmp_path):
    """Observations, rewards and flags over topics equal the core's for the same seed and actions,
    across an episode boundary (next-step autoreset) and a truncation."""
    from sensor_msgs.msg import JointState

    from rsrl_common.topics import JOINT_STATES, STREAM_QOS
    from rsrl_env_node.vector_env import make_vector_env

    env_proc = start_node("rsrl_env_node", "env_node", tmp_path, ros_args=[
        "-p", "seed:=123", "-p", "max_episode_steps:=40"])
    joint_states = []
    try:
        with spinning_node("scripted_agent") as node:
            node.create_subscription(JointState, JOINT_STATES, joint_states.append, STREAM_QOS)
            agent = ScriptedAgent(node, choose=_action_script)
            wait_for(lambda: any(k[0] >= 3 for k in agent.unique_steps()), 60,
                     "three finished episodes", process=env_proc)
    finally:
        env_proc.interrupt()
    received = agent.unique_steps()
    # the env node's own sensor_msgs/JointState: cart position / pole angle, their rates, the force
    by_stamp = {(m.header.stamp.sec, m.header.stamp.nanosec): m for m in joint_states}
    paired = 0
    for msg in received.values():
        js = by_stamp.get((msg.header.stamp.sec, msg.header.stamp.nanosec))
        if js is None:
            continue
        obs = np.asarray(msg.observation)
        assert list(js.name) == ["cart", "pole"] and js.header.frame_id == "CartPole"
        np.testing.assert_allclose(js.position, obs[[0, 2]], rtol=1e-6, atol=1e-7)
        np.testing.assert_allclose(js.velocity, obs[[1, 3]], rtol=1e-6, atol=1e-7)
        step = int(msg.step[0])
        expected_force = 0.0 if step == 0 else [-10.0, 10.0][_action_script(int(msg.episode[0]), step - 1)]
        assert list(js.effort) == [expected_force, 0.0]
        paired += 1
    assert paired > 30, f"only {paired} JointState messages match a step"

    core = make_vector_env("CartPole", num_envs=1, max_episode_steps=40, seed=123, seed_every_episode=True)
    obs = core.reset()
    episode, step = 0, 0
    checked = 0
    while episode < 3:
        msg = received[(episode, step)]
        np.testing.assert_array_equal(np.asarray(msg.observation), obs[0].astype(np.float64))
        assert list(msg.episode_seed) == core.episode_seed.tolist()   # every message of the episode
        assert msg.observation_size == 4 and msg.header.frame_id == "CartPole"
        assert list(msg.pole_length) == [0.5]
        checked += 1
        obs, reward, terminated, truncated = core.step(np.array([_action_script(episode, step)]))
        step += 1
        nxt = received[(episode, step)]
        assert (nxt.reward[0], nxt.terminated[0], nxt.truncated[0]) == (
            reward[0], terminated[0], truncated[0])
        if terminated[0] or truncated[0]:
            np.testing.assert_array_equal(np.asarray(nxt.observation), obs[0].astype(np.float64))
            obs = core.reset()
            episode, step = episode + 1, 0
    assert checked > 30


def test_stale_duplicate_future_and_invalid_actions_are_dropped_not_applied(tmp_path):
    env_proc = start_node("rsrl_env_node", "env_node", tmp_path, ros_args=["-p", "seed:=5"])
    try:
        with spinning_node("adversary") as node:
            agent = ScriptedAgent(node, choose=None)
            wait_for(lambda: agent.unique_steps().get((0, 0)), 30, "the first step", process=env_proc)
            agent.send(0, 5, 1)        # future step
            agent.send(1, 0, 1)        # future episode
            agent.send(0, 0, 7)        # out of range
            agent.send(0, 0, 1, env_id=3)  # no such environment
            agent.send(0, 0, 0)        # the valid answer: the env advances to step 1
            wait_for(lambda: agent.unique_steps().get((0, 1)), 10, "step 1", process=env_proc)
            agent.send(0, 0, 1)        # stale: step 0 is over
            agent.send(0, 1, 1)        # valid
            agent.send(0, 1, 0)        # duplicate of an action already applied -> stale now
            wait_for(lambda: agent.unique_steps().get((0, 2)), 10, "step 2", process=env_proc)
            # Nothing else may have advanced the env: no step 3 without an answer.
            threading.Event().wait(0.5)
            assert (0, 3) not in agent.unique_steps()
    finally:
        env_proc.interrupt()
    steps = agent.unique_steps()

    from rsrl_env_node.vector_env import make_vector_env
    core = make_vector_env("CartPole", seed=5, seed_every_episode=True)
    core.reset()
    core.step(np.array([0]))
    obs, *_ = core.step(np.array([1]))
    np.testing.assert_array_equal(np.asarray(steps[(0, 2)].observation), obs[0].astype(np.float64))
    log = env_proc.output
    assert "dropped actions: {" in log, log
    summary = log[log.index("dropped actions: {"):].splitlines()[0]
    for reason, count in (("future", 2), ("out_of_range", 1), ("unknown_env", 1), ("stale", 2)):
        assert f"'{reason}': {count}" in summary, summary


def _set(client_node, target, name, value):
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient

    client = AsyncParameterClient(client_node, target)
    assert client.wait_for_services(timeout_sec=20)
    future = client.set_parameters([Parameter(name, value=value)])
    wait_for(future.done, 10, f"set {name}")
    return future.result().results[0]


def _get(client_node, target, name):
    from rclpy.parameter_client import AsyncParameterClient

    client = AsyncParameterClient(client_node, target)
    future = client.get_parameters([name])
    wait_for(future.done, 10, f"get {name}")
    value = future.result().values[0]
    return value.double_value if value.type == 3 else value


def test_pole_length_parameter_refused_or_applied_at_next_episode(tmp_path):
    """Through the set_parameters service `ros2 param set` uses, under a namespace."""
    env_proc = start_node("rsrl_env_node", "env_node", tmp_path, ros_args=[
        "-r", "__ns:=/run7", "-p", "max_episode_steps:=60", "-p", "seed:=1"])
    try:
        with spinning_node("param_client", namespace="/run7") as node:
            agent = ScriptedAgent(node, choose=lambda e, s: s % 2)
            wait_for(lambda: agent.unique_steps().get((0, 3)), 30, "episode 0 running", process=env_proc)
            agent.paused.set()  # hold the env mid-episode while the parameter changes


            for bad, why in [(-1.0, "range"), (0.0, "range"), (float("nan"), ""), (float("inf"), ""),
                             (100.0, "range"), ("long", "type"), (True, "type")]:
                result = _set(node, "/run7/rsrl_env", "pole_length", bad)
                assert not result.successful, bad
                assert result.reason, bad
                assert why.lower() in result.reason.lower() or why == "", (bad, result.reason)
                assert _get(node, "/run7/rsrl_env", "pole_length") == 0.5

            assert _set(node, "/run7/rsrl_env", "pole_length", 0.7).successful
            assert _get(node, "/run7/rsrl_env", "pole_length") == 0.7
            # An INTEGER, as `ros2 param set /rsrl_env pole_length 1` sends, is that number of metres.
            result = _set(node, "/run7/rsrl_env", "pole_length", 1)
            assert result.successful, result.reason
            assert _get(node, "/run7/rsrl_env", "pole_length") == 1.0
            # Read-only parameters stay put.
            assert not _set(node, "/run7/rsrl_env", "env", "Acrobot").successful
            assert not _set(node, "/run7/rsrl_env", "num_envs", 3).successful
            held = max(agent.unique_steps())
            agent.paused.clear()
            agent.send(*held, 0)
            wait_for(lambda: agent.unique_steps().get((2, 1)), 30, "episode 2", process=env_proc)
    finally:
        env_proc.interrupt()
    steps = agent.unique_steps()
    first_changed = min(e for (e, s), m in steps.items() if m.pole_length[0] != 0.5)
    # The episode running during the change keeps 0.5 throughout; the next one runs with 1.0.
    assert all(m.pole_length[0] == 0.5 for (e, s), m in steps.items() if e < first_changed)
    assert all(m.pole_length[0] == 1.0 for (e, s), m in steps.items() if e >= first_changed)
    assert first_changed == held[0] + 1
    assert all(m.pole_length[0] in (0.5, 1.0) for m in steps.values())  # 0.7 was overtaken


def _describe(client_node, target, name):
    from rclpy.parameter_client import AsyncParameterClient

    client = AsyncParameterClient(client_node, target)
    assert client.wait_for_services(timeout_sec=20)
    future = client.describe_parameters([name])
    wait_for(future.done, 10, f"describe {name}")
    return future.result().descriptors[0]


def _replay_episode(kind, steps, episode, parameters, choose):
    """Compare one episode of the node's messages with the core's (make_env, the same physical
    parameters, gymnasium's reset(seed=the episode's seed), the same actions)."""
    from rsrl_env_node.env_kinds import make_env

    first = steps[(episode, 0)]
    core = make_env(kind, 1, int(first.step[0]) + 10_000, parameters=parameters)
    obs = core.reset(seed=int(first.episode_seed[0]))
    step = 0
    while (episode, step + 1) in steps:
        np.testing.assert_array_equal(np.asarray(steps[(episode, step)].observation), obs[0].astype(np.float64))
        obs, reward, terminated, _ = core.step(np.array([choose(episode, step)]))
        step += 1
        nxt = steps[(episode, step)]
        assert (nxt.reward[0], nxt.terminated[0]) == (reward[0], terminated[0]), (episode, step)
    np.testing.assert_array_equal(np.asarray(steps[(episode, step)].observation), obs[0].astype(np.float64))
    return step


def test_cartpole_masspole_set_mid_run_is_stamped_and_applied_from_the_next_episode(tmp_path):
    """`ros2 param set /rsrl_env masspole 0.3` mid-episode: declared with unit and range, a bad
    value refused with the reason and the old one kept, a good one (and masscart as an INTEGER)
    in force from the next episode on: in every step message's parameter_values and in the
    physics (the core with the same parameters gives the same numbers)."""
    from rsrl_common.env_spec import ALL_ENV_SPECS

    spec = ALL_ENV_SPECS["CartPole"]

    def script(episode, step):   # pushes three steps each way
        return (episode + step // 3) % 2

    env_proc = start_node("rsrl_env_node", "env_node", tmp_path, ros_args=[
        "-p", "max_episode_steps:=40", "-p", "seed:=4"])
    try:
        with spinning_node("masspole_client") as node:
            agent = ScriptedAgent(node, choose=script)
            wait_for(lambda: agent.unique_steps().get((1, 2)), 30, "episode 1 running", process=env_proc)
            agent.paused.set()   # hold the env mid-episode while the parameters change
            descriptor = _describe(node, "/rsrl_env", "masspole")
            assert "kg" in descriptor.description and "next reset" in descriptor.description
            assert (descriptor.floating_point_range[0].from_value,
                    descriptor.floating_point_range[0].to_value) == spec.parameter("masspole").valid_range == (0.01, 1.0)
            for bad, why in [(5.0, "range"), (0.0, "range"), (-0.1, "range"), (float("nan"), ""),
                             (float("inf"), ""), ("heavy", "type"), (True, "type")]:
                result = _set(node, "/rsrl_env", "masspole", bad)
                assert not result.successful and result.reason, bad
                assert why in result.reason.lower(), (bad, result.reason)
                assert _get(node, "/rsrl_env", "masspole") == 0.1
            assert _set(node, "/rsrl_env", "masspole", 0.3).successful
            result = _set(node, "/rsrl_env", "masscart", 2)   # an INTEGER, as `ros2 param set` sends
            assert result.successful, result.reason
            assert (_get(node, "/rsrl_env", "masspole"), _get(node, "/rsrl_env", "masscart")) == (0.3, 2.0)
            assert _get(node, "/rsrl_env", "pole_length") == 0.5   # the others untouched
            held = max(agent.unique_steps())
            agent.paused.clear()
            agent.send(*held, script(*held))
            wait_for(lambda: agent.unique_steps().get((held[0] + 2, 0)), 30, "two more episodes",
                     process=env_proc)
    finally:
        env_proc.interrupt()
    assert "masspole 0.3 kg from each environment's next episode on" in env_proc.output
    steps = agent.unique_steps()
    assert all(list(m.parameter_names) == list(spec.parameter_names) for m in steps.values())
    nominal = spec.nominal_parameters()
    changed = {**nominal, "masspole": 0.3, "masscart": 2.0}
    for (episode, step), msg in steps.items():
        expected = changed if episode > held[0] else nominal   # never mid-episode
        assert list(msg.parameter_values) == list(expected.values()), (episode, step)
        assert list(msg.pole_length) == [0.5]
    # the episode running during the change ran nominal physics to its end, the next one the new
    assert _replay_episode("CartPole", steps, held[0], {}, script) >= held[1]
    assert _replay_episode("CartPole", steps, held[0] + 1, {"masspole": 0.3, "masscart": 2.0}, script) > 5


def test_acrobot_link_parameters_at_start_up_are_in_force_and_stamped(tmp_path):
    """-p link_mass_2:=2 (an INTEGER) -p link_length_2:=1.5: the Acrobot node runs them from its
    first episode, logs them, and stamps every step message with them."""
    from rsrl_common.env_spec import ALL_ENV_SPECS

    spec = ALL_ENV_SPECS["Acrobot"]

    def script(episode, step):   # swing: torque -1 / +1, four steps each
        return 2 * ((step // 4) % 2)

    env_proc = start_node("rsrl_env_node", "env_node", tmp_path, ros_args=[
        "-p", "env:=Acrobot", "-p", "max_episode_steps:=15", "-p", "seed:=6",
        "-p", "link_mass_2:=2", "-p", "link_length_2:=1.5"])
    try:
        with spinning_node("acrobot_agent") as node:
            agent = ScriptedAgent(node, choose=script)
            wait_for(lambda: agent.unique_steps().get((1, 0)), 30, "episode 1", process=env_proc)
            assert _get(node, "/rsrl_env", "link_mass_2") == 2.0
            assert not _set(node, "/rsrl_env", "link_mass_1", 11.0).successful   # range [0.1, 10] kg
            assert _get(node, "/rsrl_env", "link_mass_1") == 1.0
    finally:
        env_proc.interrupt()
    assert "pole_length 1 m (consistent), link_length_2 1.5 m, link_mass_2 2 kg" in env_proc.output
    steps = agent.unique_steps()
    parameters = {**spec.nominal_parameters(), "link_length_2": 1.5, "link_mass_2": 2.0}
    for msg in steps.values():
        assert list(msg.parameter_names) == list(spec.parameter_names)
        assert list(msg.parameter_values) == list(parameters.values())
        assert list(msg.pole_length) == [1.0]
    assert _replay_episode("Acrobot", steps, 0, {"link_length_2": 1.5, "link_mass_2": 2.0}, script) == 15


def test_reset_service_with_seed_restarts_the_same_initial_state(tmp_path):
    from rsrl_env_node.vector_env import make_vector_env
    from rsrl_msgs.srv import Reset

    env_proc = start_node("rsrl_env_node", "env_node", tmp_path, ros_args=["-p", "seed:=9"])
    try:
        with spinning_node("resetter") as node:
            agent = ScriptedAgent(node, choose=None)
            wait_for(lambda: agent.unique_steps().get((0, 0)), 30, "first step", process=env_proc)
            client = node.create_client(Reset, "env/reset")
            assert client.wait_for_service(timeout_sec=20)
            responses = []
            for use_seed, seed in ((True, 77), (True, -4)):
                request = Reset.Request(use_seed=use_seed, seed=seed)
                future = client.call_async(request)
                wait_for(future.done, 10, "reset response", process=env_proc)
                responses.append(future.result())
            wait_for(lambda: agent.unique_steps().get((1, 0)), 10, "episode 1", process=env_proc)
    finally:
        env_proc.interrupt()
    assert responses[0].success and responses[0].episode == 1 and list(responses[0].episodes) == [1]
    assert responses[0].run_id == agent.unique_steps()[(1, 0)].run_id != 0
    assert not responses[1].success and "seed" in responses[1].message
    from rsrl_env_node.vector_env import episode_seed
    assert list(agent.unique_steps()[(1, 0)].episode_seed) == [episode_seed(77, 0)]
    expected = make_vector_env("CartPole", seed=77, seed_every_episode=True).reset()[0]
    np.testing.assert_array_equal(np.asarray(agent.unique_steps()[(1, 0)].observation),
                                  expected.astype(np.float64))


def test_realtime_mode_advances_by_itself_holding_the_last_action(tmp_path):
    env_proc = start_node("rsrl_env_node", "env_node", tmp_path, ros_args=[
        "-p", "mode:=realtime", "-p", "rate_hz:=200.0", "-p", "env:=Acrobot", "-p", "seed:=3"])
    try:
        with spinning_node("observer") as node:
            agent = ScriptedAgent(node, choose=None)
            wait_for(lambda: agent.count() >= 20, 30, "20 steps without any action", process=env_proc)
            result = _set(node, "/rsrl_env", "rate_hz", 0)  # zero Hz is refused
            assert not result.successful
    finally:
        env_proc.interrupt()
    steps = agent.unique_steps()
    assert len(steps) >= 20
    assert all(len(m.observation) == 6 for m in steps.values())
    # With action 0 held, the core gives the same trajectory.
    from rsrl_env_node.vector_env import make_vector_env
    # (The first steps may go out before the subscription matches: realtime waits for nobody.)
    # (On a loaded machine the subscription may match only after episode 0: the core then
    # follows the env node through its resets, which continue the same seeded stream.)
    core = make_vector_env("Acrobot", seed=3, seed_every_episode=True)
    core.reset()
    compared, episode, t = 0, 0, 0
    while (episode, t) < max(steps):
        obs, _, terminated, truncated = core.step(np.array([0]))
        t += 1
        if terminated[0] or truncated[0]:
            if (episode, t) in steps:
                np.testing.assert_array_equal(np.asarray(steps[(episode, t)].observation), obs[0].astype(np.float64))
                compared += 1
            obs = core.reset(mask=np.array([True]))
            episode, t = episode + 1, 0
        if (episode, t) in steps:
            np.testing.assert_array_equal(np.asarray(steps[(episode, t)].observation), obs[0].astype(np.float64))
            compared += 1
    assert compared >= 10


def test_ctrl_c_shuts_down_cleanly(tmp_path):
    env_proc = start_node("rsrl_env_node", "env_node", tmp_path)
    wait_for(lambda: "publishing" in env_proc.output, 30, "start-up", process=env_proc)
    assert env_proc.interrupt() == 0
    assert "shutting down" in env_proc.output
    assert "Traceback" not in env_proc.output


@pytest.mark.parametrize("args, message", [
    (["-p", "env:=MountainCar"], "parameter env must be one of"),
    (["-p", "env:=InvertedPendulum", "-p", "pole_mass:=-1.0"], "parameter pole_mass must be within [0.5, 50]"),
    (["-p", "masspole:=5.0"], "parameter masspole must be within [0.01, 1"),
    (["-p", "env:=Acrobot", "-p", "link_length_2:=0.0"], "parameter link_length_2 must be within [0.2, 3"),
])
def test_bad_startup_parameter_exits_with_a_reason(tmp_path, args, message):
    env_proc = start_node("rsrl_env_node", "env_node", tmp_path, ros_args=args)
    wait_for(lambda: not env_proc.alive(), 30, "exit")
    assert env_proc.popen.returncode == 2
    assert message in env_proc.output


class ContinuousAgent(ScriptedAgent):
    """ScriptedAgent for a continuous kind: answers in Action.action_values (a list per entry)."""

    def send(self, episode, step, action, env_id=0):
        from rsrl_msgs.msg import Action

        msg = Action()
        msg.env_id, msg.episode, msg.step = [env_id], [episode], [step]
        msg.action_values = [float(a) for a in np.atleast_1d(action)]
        self.publisher.publish(msg)


def _push(episode, step):
    """A deterministic float32 push for InvertedPendulum (within its [-3, 3] bounds)."""
    return np.float32(0.8 * math.sin(1.7 * episode + 0.9 * step))


def test_inverted_pendulum_node_equals_gymnasium_and_takes_pole_mass_live(tmp_path):
    """-p env:=InvertedPendulum: continuous actions in action_values, each episode gymnasium's
    reset(seed=episode_seed) with the same actions; pole_mass declared with its descriptor, a bad
    value refused with the reason, a good one (an INTEGER, as `ros2 param set` sends) applied at
    the next episode and stamped in parameter_values; a wrong-sized action dropped."""
    import gymnasium as gym
    from rclpy.parameter_client import AsyncParameterClient

    from rsrl_common.env_spec import ALL_ENV_SPECS
    from rsrl_env_node.vector_env import episode_seed

    spec = ALL_ENV_SPECS["InvertedPendulum"]
    env_proc = start_node("rsrl_env_node", "env_node", tmp_path, ros_args=[
        "-p", "env:=InvertedPendulum", "-p", "seed:=5", "-p", "max_episode_steps:=25"])
    try:
        with spinning_node("continuous_agent") as node:
            agent = ContinuousAgent(node, choose=_push)
            wait_for(lambda: agent.unique_steps().get((1, 0)), 30, "episode 1", process=env_proc)
            agent.paused.set()   # hold the env mid-episode while the parameter changes
            client = AsyncParameterClient(node, "/rsrl_env")
            assert client.wait_for_services(timeout_sec=20)
            future = client.describe_parameters(["pole_mass"])
            wait_for(future.done, 10, "describe pole_mass")
            descriptor = future.result().descriptors[0]
            assert "kg" in descriptor.description and "next reset" in descriptor.description
            assert (descriptor.floating_point_range[0].from_value,
                    descriptor.floating_point_range[0].to_value) == spec.parameter("pole_mass").valid_range
            for bad in (-1.0, 60.0, float("nan"), "heavy"):
                result = _set(node, "/rsrl_env", "pole_mass", bad)
                assert not result.successful and result.reason, bad
                assert _get(node, "/rsrl_env", "pole_mass") == spec.parameter("pole_mass").nominal
            result = _set(node, "/rsrl_env", "pole_mass", 60.0)
            assert "pole_mass" in result.reason and "50" in result.reason, result.reason
            result = _set(node, "/rsrl_env", "pole_mass", 7)
            assert result.successful, result.reason
            assert _get(node, "/rsrl_env", "pole_mass") == 7.0
            held = max(agent.unique_steps())
            agent.send(*held, [0.1, 0.2])   # two numbers for a one-dimensional action: dropped
            threading.Event().wait(0.5)
            assert max(agent.unique_steps()) == held   # not applied: the env did not advance
            agent.paused.clear()
            agent.send(*held, _push(*held))
            wait_for(lambda: agent.unique_steps().get((held[0] + 2, 1)), 30, "two more episodes",
                     process=env_proc)
    finally:
        env_proc.interrupt()
    assert "malformed" in env_proc.output, env_proc.output
    steps = agent.unique_steps()
    names = list(steps[(0, 0)].parameter_names)
    assert names == list(spec.parameter_names)
    mass_column = names.index("pole_mass")
    nominal = [p.nominal for p in spec.parameters]
    for (episode, step), msg in steps.items():
        assert msg.header.frame_id == "InvertedPendulum" and msg.observation_size == 4
        expected = nominal.copy()
        if episode > held[0]:   # the change took force at the next reset, never mid-episode
            expected[mass_column] = 7.0
        assert list(msg.parameter_values) == expected, (episode, step)
        assert math.isnan(msg.pole_length[0])
        assert list(msg.episode_seed) == [episode_seed(5, episode)]
    # the episodes at nominal parameters are gymnasium's, number for number
    reference = gym.make("InvertedPendulum-v5", max_episode_steps=25)
    compared = 0
    for episode in range(held[0] + 1):
        obs, _ = reference.reset(seed=episode_seed(5, episode))
        step = 0
        while True:
            msg = steps[(episode, step)]
            np.testing.assert_array_equal(np.asarray(msg.observation), obs)
            obs, reward, terminated, truncated, _ = reference.step(np.array([_push(episode, step)]))
            step += 1
            nxt = steps[(episode, step)]
            assert (nxt.reward[0], nxt.terminated[0], nxt.truncated[0]) == (reward, terminated, truncated)
            compared += 1
            if terminated or truncated:
                np.testing.assert_array_equal(np.asarray(nxt.observation), obs)
                break
    assert compared >= 5
