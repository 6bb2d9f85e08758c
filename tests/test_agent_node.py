"""The agent node over real DDS, env and agent in separate processes (lockstep, 200-step cap).

- learning: R-REINFORCE (beta -0.1, lr 0.01, seeds 0) raises the 20-episode average return of
  CartPole above 100 within 220 episodes (in-process the same seeds first exceed it at episode
  ~205 -- and the run over topics is the same run, see the equivalence test);
- equivalence: the same seeds over topics and in local_loop end with the same parameters
  (R-REINFORCE after those 220 episodes, R-AC after 15);
- checkpoints: SIGKILL mid-training, restart with the same checkpoint_dir -> resumes;
- protocol robustness with hand-made EnvStep sequences; parameter refusal; train -> eval.
Runtime here: about 2-3 minutes on 2 shared cores (most of it the 220-episode run).
"""
from __future__ import annotations

import re
import threading

import numpy as np
import pytest
from ros_support import spinning_node, start_node, wait_for

pytestmark = pytest.mark.ros

CARTPOLE = dict(env="CartPole", max_episode_steps=200, seed=0)


def ros_params(**params) -> list[str]:
    args = []
    for name, value in params.items():
        text = ("true" if value else "false") if isinstance(value, bool) else str(value)
        args += ["-p", f"{name}:={text}"]
    return args


def start_env(tmp_path, namespace, name="env", **params):
    return start_node("rsrl_env_node", "env_node", tmp_path, name=name,
                      ros_args=ros_params(**params) + ["-r", f"__ns:={namespace}"])


def start_agent(tmp_path, namespace, name="agent", **params):
    return start_node("rsrl_agent_node", "agent_node", tmp_path, name=name,
                      ros_args=ros_params(**params) + ["-r", f"__ns:={namespace}"])


class Summaries:
    """Collects the EpisodeSummary messages of one namespace."""

    def __init__(self, node, namespace):
        from rsrl_common.topics import EPISODE_SUMMARY, STREAM_QOS
        from rsrl_msgs.msg import EpisodeSummary
        self.items = []
        self._lock = threading.Lock()
        node.create_subscription(EpisodeSummary, f"{namespace}/{EPISODE_SUMMARY}", self._add, STREAM_QOS)

    def _add(self, msg):
        with self._lock:
            self.items.append(msg)

    def __len__(self):
        with self._lock:
            return len(self.items)

    def snapshot(self):
        with self._lock:
            return list(self.items)


def start_env_and_agent(tmp_path, namespace, env_params, agent_params):
    """`rsrl_bringup env_agent`: both nodes in one process, each given its own parameters."""
    targeted = [arg if arg == "-p" else f"{node}:{arg}"
                for node, params in (("rsrl_env", env_params), ("rsrl_agent", agent_params))
                for arg in ros_params(**params)]
    return start_node("rsrl_bringup", "env_agent", tmp_path, name="env_agent" + namespace.replace("/", "_"),
                      ros_args=targeted + ["-r", f"__ns:={namespace}"])


def start_graph(tmp_path, namespace, env_params, agent_params, one_process=False, listener=None):
    """(env process, agent process): two processes, or env_agent twice (one process).

    With `listener` (a node subscribed to the agent's summaries), two processes start agent
    first and the env only once the listener has discovered the agent: the first episodes of a
    fresh policy end within milliseconds, and their summaries would go out before discovery."""
    if one_process:
        pair = start_env_and_agent(tmp_path, namespace, env_params, agent_params)
        return pair, pair
    agent = start_agent(tmp_path, namespace, name="agent" + namespace.replace("/", "_"), **agent_params)
    if listener is not None:
        from rsrl_common.topics import EPISODE_SUMMARY
        wait_for(lambda: listener.count_publishers(f"{namespace}/{EPISODE_SUMMARY}") > 0, 60,
                 "the listener to discover the agent", process=agent)
    return start_env(tmp_path, namespace, name="env" + namespace.replace("/", "_"), **env_params), agent


def train_over_topics(tmp_path, namespace, episodes, agent_params, env_params=CARTPOLE, timeout=240,
                      one_process=False):
    """Run env + agent (two processes, or one: env_agent) until the agent exits at max_episodes;
    returns (summaries, checkpoint agents, the agent's output)."""
    from rsrl_agent_node.algorithms import latest_checkpoint, load
    ckpt_dir = tmp_path / f"ckpt{namespace.replace('/', '_')}"
    agent_params = dict(max_episodes=episodes, checkpoint_dir=str(ckpt_dir), checkpoint_every=0, **agent_params)
    with spinning_node("summary_listener" + namespace.replace("/", "_")) as node:
        summaries = Summaries(node, namespace)
        env, agent = start_graph(tmp_path, namespace, env_params, agent_params, one_process, listener=node)
        try:
            wait_for(lambda: agent.popen.poll() is not None, timeout, f"the agent to finish {episodes} episodes",
                     poll=0.2, process=None if one_process else env)
            assert agent.popen.returncode == 0, agent.output[-3000:]
            assert "FATAL" not in agent.output and "Traceback" not in agent.output, agent.output[-3000:]
            if not one_process:   # in one process the first summaries can go out before discovery
                wait_for(lambda: len(summaries) >= episodes, 30, "every episode summary")  # 10 s timed out once on a loaded machine
        finally:
            agent.interrupt()
            env.interrupt()
    return summaries.snapshot(), load(latest_checkpoint(ckpt_dir)), agent.output


def train_in_process(algorithm, episodes, seed, **hyper):
    import torch

    from rsrl_agent_node.algorithms import make_agents
    from rsrl_agent_node.algorithms.defaults import DEFAULTS
    from rsrl_agent_node.local_loop import run_episodes
    from rsrl_env_node.vector_env import make_vector_env
    torch.set_num_threads(1)
    hyper.setdefault("critic_hidden", int(DEFAULTS[algorithm]["critic_hidden"]) or None)  # the node's default
    agents = make_agents(algorithm, 4, 2, 16, seed=seed, **hyper)
    env = make_vector_env("CartPole", num_envs=1, max_episode_steps=200, pole_length=0.5,
                          length_convention="consistent", seed=seed, seed_every_episode=True)   # as the env node
    return run_episodes(agents, env, episodes)[0], agents


# Alg. 1's weight (the default weight_form "alg1"); in-process, with the env node's per-episode
# seeds, the 20-episode average first passes 100 at episode 109 for seed 5.
REINFORCE = dict(algorithm="r_reinforce", beta=-0.1, gamma=0.99, lr_actor=0.01, seed=5)
REINFORCE_EPISODES = 220


@pytest.fixture(scope="module")
def reinforce_run(tmp_path_factory):
    return train_over_topics(tmp_path_factory.mktemp("reinforce"), "/reinforce", REINFORCE_EPISODES, REINFORCE,
                             env_params=dict(CARTPOLE, seed=REINFORCE["seed"]))


def test_r_reinforce_learns_cartpole_over_topics(reinforce_run):
    summaries, agents, _ = reinforce_run
    returns = np.array([s.episode_return for s in summaries])
    assert [s.training_episodes for s in summaries] == list(range(1, REINFORCE_EPISODES + 1))
    assert all(s.mode == "train" and s.algorithm == "r_reinforce" and s.beta == -0.1 for s in summaries)
    assert all(s.length == s.episode_return for s in summaries)  # CartPole: reward 1 per step
    assert all(s.terminated or s.length == 200 for s in summaries)  # truncated only at the cap
    averages = np.convolve(returns, np.ones(20) / 20, mode="valid")
    first = returns[:20].mean()
    print(f"first 20 episodes {first:.1f}, best 20-episode average {averages.max():.1f} "
          f"(above 100 first at episode {int(np.argmax(averages > 100)) + 20})")
    assert first < 50, "the untrained policy should be poor"
    assert averages.max() > 100, f"no 20-episode average above 100 in {REINFORCE_EPISODES} episodes"
    assert int(agents.updates_done[0]) == REINFORCE_EPISODES


def _assert_same_parameters(over_topics, in_process):
    assert int(over_topics.episodes_completed[0]) == int(in_process.episodes_completed[0])
    assert int(over_topics.steps_done[0]) == int(in_process.steps_done[0])
    np.testing.assert_allclose(over_topics.actor.flat.detach().numpy(), in_process.actor.flat.detach().numpy(),
                               atol=1e-5, rtol=0)
    if in_process.has_critic:
        np.testing.assert_allclose(over_topics.critic.flat.detach().numpy(),
                                   in_process.critic.flat.detach().numpy(), atol=1e-5, rtol=0)


def test_r_reinforce_over_topics_equals_local_loop(reinforce_run):
    summaries, over_topics, _ = reinforce_run
    hyper = {k: v for k, v in REINFORCE.items() if k not in ("algorithm", "seed")}
    records, in_process = train_in_process("r_reinforce", REINFORCE_EPISODES, REINFORCE["seed"], **hyper)
    assert [s.episode_return for s in summaries] == [r.episode_return for r in records]
    np.testing.assert_allclose([s.discounted_return for s in summaries], [r.discounted_return for r in records],
                               rtol=1e-12)
    _assert_same_parameters(over_topics, in_process)


def test_r_ac_over_topics_equals_local_loop(tmp_path):
    hyper = dict(beta=-0.001, gamma=0.99, lr_actor=0.002, lr_critic=0.002)
    episodes = 15
    summaries, over_topics, _ = train_over_topics(
        tmp_path, "/rac", episodes, dict(algorithm="r_ac", seed=5, **hyper), env_params=dict(CARTPOLE, seed=5))
    records, in_process = train_in_process("r_ac", episodes, 5, **hyper)
    assert [s.episode_return for s in summaries] == [r.episode_return for r in records]
    assert int(over_topics.updates_done[0]) == sum(r.length for r in records)  # one update per step
    _assert_same_parameters(over_topics, in_process)


PENDULUM = dict(env="Pendulum", max_episode_steps=50, seed=5)


def test_gaussian_r_ac_on_pendulum_over_topics_equals_local_loop(tmp_path):
    """A continuous kind: the Gaussian policy's actions go out in Action.action_values (float32)
    and the run over topics is the in-process run (local_loop, with the env node's seeds)."""
    import torch

    from rsrl_agent_node.algorithms import make_agents
    from rsrl_agent_node.local_loop import run_episodes
    from rsrl_common.env_spec import ALL_ENV_SPECS
    from rsrl_env_node.env_kinds import make_env
    torch.set_num_threads(1)
    hyper = dict(beta=-0.01, gamma=0.99, lr_actor=0.002, lr_critic=0.02)
    episodes = 6
    summaries, over_topics, _ = train_over_topics(
        tmp_path, "/gauss", episodes, dict(algorithm="r_ac", seed=5, env="Pendulum", **hyper), env_params=PENDULUM)
    spec = ALL_ENV_SPECS["Pendulum"]
    in_process = make_agents("r_ac", spec.observation_size, 0, 16, seed=5, critic_hidden=64, action_low=spec.action_low,
                             action_high=spec.action_high, **hyper)
    env = make_env("Pendulum", 1, max_episode_steps=50, seed=5, seed_every_episode=True)   # as the env node
    records = run_episodes(in_process, env, episodes)[0]
    assert over_topics.continuous and [s.length for s in summaries] == [50] * episodes
    assert [s.episode_return for s in summaries] == [r.episode_return for r in records]
    assert all(list(s.parameter_names) == ["m", "l", "g"] for s in summaries)
    assert all(list(s.parameter_values) == [p.nominal for p in spec.parameters] for s in summaries)
    _assert_same_parameters(over_topics, in_process)
    assert float((over_topics.actor.flat[0, -1]).abs()) > 0        # sigma was learnt over topics too


def test_r_ac_in_one_process_equals_local_loop(tmp_path):
    """env_agent (both nodes in one process) is the same loop over the same topics: same run."""
    hyper = dict(beta=-0.001, gamma=0.99, lr_actor=0.002, lr_critic=0.002)
    episodes = 15
    _, in_one_process, output = train_over_topics(
        tmp_path, "/rac_one", episodes, dict(algorithm="r_ac", seed=5, log_every=1, **hyper),
        env_params=dict(CARTPOLE, seed=5), one_process=True)
    records, in_process = train_in_process("r_ac", episodes, 5, **hyper)
    # Both nodes start at once, so a listener can miss the first summaries (a discovery race): the
    # returns come from the agent's own log line of every episode instead.
    logged = [float(r) for r in re.findall(r"train episode \d+: return ([-\d.e+]+),", output)]
    assert logged == [r.episode_return for r in records]
    _assert_same_parameters(in_one_process, in_process)
    assert re.search(r"rsrl_env\]: shutting down after \d+ steps", output), output[-2000:]   # the env too


# The listener may match the agent's publisher after its first summaries went out. Two processes
# wait for it (start_graph's listener), but env_agent starts both nodes at once, and there a fresh
# policy finishes ~40 episodes per environment per second: the compared window starts well after
# any discovery delay (once, in CI, episodes 2-11 of every environment had all gone out unseen).
FIRST_COMPARED = 150


def eval_episodes(tmp_path, namespace, one_process, per_env=10):
    """(env_id, episode) -> (return, length, pole length) of `per_env` eval episodes of each of
    8 environments (fresh weights, seed 2, pole lengths drawn per episode)."""
    env_params = dict(CARTPOLE, seed=2, num_envs=8, pole_length_range=[0.3, 0.8])
    agent_params = dict(mode="eval", seed=2, log_every=1000000)
    with spinning_node("eval_listener" + namespace.replace("/", "_")) as node:
        summaries = Summaries(node, namespace)
        env, agent = start_graph(tmp_path, namespace, env_params, agent_params, one_process, listener=node)

        def episodes():
            return {(s.env_id, s.episode): (s.episode_return, s.length, s.pole_length)
                    for s in summaries.snapshot() if FIRST_COMPARED <= s.episode < FIRST_COMPARED + per_env}
        try:
            wait_for(lambda: len(episodes()) == 8 * per_env, 120, f"{per_env} eval episodes of each environment",
                     poll=0.2, process=env)
        finally:
            for process in {agent, env}:
                process.interrupt()
    return episodes()


def test_eval_in_one_process_equals_two_processes(tmp_path):
    """The frozen policy's answers do not depend on the layout: the same episodes, one by one."""
    apart = eval_episodes(tmp_path, "/eval_apart", one_process=False)
    together = eval_episodes(tmp_path, "/eval_together", one_process=True)
    assert together == apart
    assert len({length for _, _, length in apart.values()}) > 40   # lengths drawn per episode


def test_resumes_from_checkpoint_after_sigkill(tmp_path):
    from rsrl_agent_node.algorithms import latest_checkpoint, load
    ns, ckpt = "/resume", tmp_path / "ckpt"
    params = dict(REINFORCE, checkpoint_dir=str(ckpt), checkpoint_every=5)
    with spinning_node("resume_listener") as node:
        summaries = Summaries(node, ns)
        env = start_env(tmp_path, ns, **CARTPOLE)
        agent = start_agent(tmp_path, ns, **params)
        try:
            wait_for(lambda: len(summaries) >= 12, 60, "12 training episodes", process=agent)
            agent.kill()  # SIGKILL: no shutdown save
            before = len(summaries)
            saved = load(latest_checkpoint(ckpt))
            resumed_from = int(saved.episodes_completed[0])
            assert resumed_from >= 10 and resumed_from % 5 == 0
            assert env.alive()
            # log_every 1: the restarted agent's own log names every episode it trains. Its first
            # summaries can be published before the listener has discovered the new publisher
            # (at ~50 episodes/s on a fast machine), so the listener alone cannot show where it began.
            again = start_agent(tmp_path, ns, name="agent_again", log_every=1, **params)
            wait_for(lambda: f"train episode {resumed_from + 3}:" in again.output, 60,
                     "training to continue after the restart", process=again)
            assert "resumed from" in again.output
            assert f"training episodes so far {resumed_from};" in again.output
            trained = [int(n) for n in re.findall(r"train episode (\d+):", again.output)]
            assert trained[:3] == [resumed_from + 1, resumed_from + 2, resumed_from + 3]
            # the killed agent trained at most checkpoint_every - 1 episodes past its checkpoint
            wait_for(lambda: any(s.training_episodes > resumed_from + 5 for s in summaries.snapshot()[before:]), 30,
                     "a summary of the restarted agent", process=again)
            assert env.alive(), "the env kept serving"
            again.interrupt()
            assert int(load(latest_checkpoint(ckpt)).episodes_completed[0]) >= resumed_from + 3
        finally:
            agent.kill()
            env.interrupt()


def test_refuses_a_checkpoint_with_other_hyperparameters(tmp_path):
    import torch

    from rsrl_agent_node.algorithms import make_agents, save
    save(make_agents("r_reinforce", 4, 2, 16, beta=-0.5, lr_actor=0.01, seed=0), tmp_path / "ckpt" / "agent_000000001.pt")
    agent = start_agent(tmp_path, "/refuse", **dict(REINFORCE, checkpoint_dir=str(tmp_path / "ckpt")))
    wait_for(lambda: agent.popen.poll() is not None, 30, "the agent to refuse the checkpoint")
    assert agent.popen.returncode != 0
    assert "other hyperparameters" in agent.output and "beta" in agent.output, agent.output
    del torch


# --- protocol robustness: the test node plays the env ------------------------------------------
class FakeEnv:
    def __init__(self, node, namespace):
        from rsrl_common.topics import ACTION, ENV_STEP, STREAM_QOS
        from rsrl_msgs.msg import Action, EnvStep
        self.EnvStep = EnvStep
        self.publisher = node.create_publisher(EnvStep, f"{namespace}/{ENV_STEP}", STREAM_QOS)
        self.answers = []   # (episode, step, action) per answered entry
        self._lock = threading.Lock()
        node.create_subscription(Action, f"{namespace}/{ACTION}", self._on_action, STREAM_QOS)

    def _on_action(self, msg):
        with self._lock:
            self.answers += list(zip(msg.episode, msg.step, msg.action))

    def answers_for(self, episode, step):
        with self._lock:
            return [a for e, t, a in self.answers if (e, t) == (episode, step)]

    def message(self, episode, step, reward=1.0, terminated=False, truncated=False, n=1, observation=None):
        from rsrl_common import arrays
        msg = self.EnvStep()
        msg.header.frame_id = "CartPole"
        msg.env_id = arrays.uint32s(np.arange(n))
        msg.episode = arrays.uint32s([episode] * n)
        msg.step = arrays.uint32s([step] * n)
        msg.observation_size = 4
        obs = np.tile([0.01 * step, 0.0, 0.02, 0.0], n) if observation is None else observation
        msg.observation = arrays.float64s(obs)
        msg.reward = arrays.float64s([0.0 if step == 0 else reward] * n)
        msg.terminated = [terminated] * n
        msg.truncated = [truncated] * n
        msg.pole_length = arrays.float64s([0.5] * n)
        return msg

    def send(self, episode, step, process, count=1, **kw):
        """Publish one entry and wait until the agent has answered it `count` times."""
        self.publisher.publish(self.message(episode, step, **kw))
        return wait_for(lambda: len(self.answers_for(episode, step)) >= count and self.answers_for(episode, step),
                        15, f"the answer to episode {episode} step {step}", process=process)


def test_protocol_robustness(tmp_path):
    from rsrl_agent_node.algorithms import latest_checkpoint, load
    ns, ckpt = "/proto", tmp_path / "ckpt"
    with spinning_node("fake_env") as node:
        env = FakeEnv(node, ns)
        summaries = Summaries(node, ns)
        agent = start_agent(tmp_path, ns, **dict(REINFORCE, checkpoint_dir=str(ckpt)))
        try:
            wait_for(lambda: env.publisher.get_subscription_count() > 0, 30, "the agent to subscribe", process=agent)
            wait_for(lambda: "listening on" in agent.output, 30, "the agent to start", process=agent)
            first = env.send(0, 0, agent)
            assert env.send(0, 0, agent, count=2) == first * 2          # duplicate: same action again
            env.send(0, 1, agent)
            env.send(0, 2, agent)
            env.send(0, 4, agent)                                       # gap -> episode 0 abandoned
            env.send(0, 5, agent)                                       # still answered (unsynchronised)
            for t in range(4):                                          # episode 1: complete, 3 steps
                env.send(1, t, agent, terminated=(t == 3))
            assert env.answers_for(1, 3) == [0]                         # final entry answered with 0
            env.send(2, 0, agent)
            env.send(2, 1, agent)
            env.send(1, 2, agent)                                       # old episode -> episode 2 abandoned
            env.send(3, 0, agent)
            env.send(3, 1, agent)
            for t in range(3):                                          # step 0 mid-episode 3 -> restart
                env.send(4, t, agent, truncated=(t == 2))               # episode 4: complete, 2 steps
            # malformed: wrong observation length, NaN, arrays of different lengths -- dropped
            env.publisher.publish(env.message(5, 0, observation=[0.0, 1.0]))
            env.publisher.publish(env.message(5, 0, observation=[0.0, np.nan, 0.0, 0.0]))
            bad = env.message(5, 0)
            bad.reward = [0.0, 0.0]
            env.publisher.publish(bad)
            env.publisher.publish(env.message(5, 0, n=2))              # two envs in train mode: refused
            env.send(5, 0, agent)                                       # and the loop goes on
            wait_for(lambda: len(summaries) >= 2, 10, "the two complete episodes' summaries")
        finally:
            code = agent.interrupt()
    assert code == 0, agent.output[-3000:]
    out = agent.output
    assert env.answers_for(5, 0) and len(env.answers_for(5, 0)) == 1   # the malformed ones got no answer
    done = summaries.snapshot()
    assert [(s.episode, s.length, s.training_episodes, s.terminated) for s in done] == [(1, 3, 1, True), (4, 2, 2, False)]
    assert [s.episode_return for s in done] == [3.0, 2.0]
    assert abs(done[0].discounted_return - (1 + 0.99 + 0.99 ** 2)) < 1e-12
    shutdown = re.search(r"shutting down: .*", out).group(0)
    for reason in ("'duplicate': 1", "'gap': 1", "'unsynchronised': 1", "'old_episode': 1", "'restart': 1"):
        assert reason in shutdown.split("abandoned")[0], shutdown
    assert "abandoned episodes: {" in shutdown
    abandoned = shutdown.split("abandoned episodes: ")[1]
    for reason in ("'gap': 1", "'old_episode': 1", "'restart': 1"):
        assert reason in abandoned, shutdown
    assert "malformed messages: 3" in shutdown and "refused multi-env messages: 1" in shutdown, shutdown
    # nothing was learnt from the abandoned partial episodes: two updates, one per complete episode
    saved = load(latest_checkpoint(ckpt))
    assert int(saved.episodes_completed[0]) == 2 and int(saved.updates_done[0]) == 2


def test_protocol_core_unit():
    """The same rules without ROS: an unexpected entry never reaches observe()."""
    from rsrl_agent_node.algorithms import make_agents
    from rsrl_agent_node.protocol import Entry, OnlineAgent
    agents = make_agents("r_ac", 4, 2, 16, beta=-0.01, lr_actor=0.01, lr_critic=0.01, seed=1)
    online = OnlineAgent(agents, 0.99)
    obs = np.array([0.0, 0.1, 0.0, -0.1])
    entry = lambda e, t, **kw: Entry(0, e, t, obs, 0.0 if t == 0 else 1.0, kw.get("term", False), False, 0.5)
    online.answer(entry(0, 0)); online.answer(entry(0, 1))
    assert int(agents.updates_done[0]) == 1
    counter = int(agents.rng_counter[0])
    online.answer(entry(0, 1))                      # duplicate: no draw, no update
    assert int(agents.rng_counter[0]) == counter and int(agents.updates_done[0]) == 1
    online.answer(entry(0, 3))                      # gap: abandoned, no update
    online.answer(entry(0, 4, term=True))           # unsynchronised final entry: answered 0
    assert int(agents.updates_done[0]) == 1 and int(agents.episodes_completed[0]) == 0
    online.answer(entry(1, 0))
    action, record = online.answer(entry(1, 1, term=True))
    assert action == 0 and record.length == 1 and record.training_episodes == 1
    assert int(agents.updates_done[0]) == 2
    assert dict(online.abandoned) == {"gap": 1}


# --- parameters --------------------------------------------------------------------------------
def test_parameter_changes(tmp_path):
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient
    ns = "/params"
    with spinning_node("param_client") as node:
        summaries = Summaries(node, ns)
        env = start_env(tmp_path, ns, **CARTPOLE)
        # beta:=-1 is an INTEGER on the command line: taken as the double -1.0
        agent = start_agent(tmp_path, ns, algorithm="r_reinforce", beta=-1, seed=0)
        client = AsyncParameterClient(node, f"{ns}/rsrl_agent")
        try:
            assert client.wait_for_services(timeout_sec=30), agent.output

            def call(future):
                wait_for(future.done, 10, "the parameter service", process=agent)
                return future.result()

            def get(name):
                return call(client.get_parameters([name])).values[0]

            assert get("beta").double_value == -1.0
            for name, value in (("beta", -0.5), ("algorithm", "r_ac"), ("lr_actor", 0.1), ("beta", 2)):
                result = call(client.set_parameters([Parameter(name, value=value)])).results[0]
                assert not result.successful and "read-only parameter" in result.reason, (name, result.reason)
            assert get("beta").double_value == -1.0 and get("algorithm").string_value == "r_reinforce"
            wait_for(lambda: len(summaries) >= 2, 30, "training episodes", process=agent)
            result = call(client.set_parameters([Parameter("mode", value="eval")])).results[0]
            assert result.successful, result.reason
            bad = call(client.set_parameters([Parameter("mode", value="explore")])).results[0]
            assert not bad.successful and "mode" in bad.reason
            wait_for(lambda: any(s.mode == "eval" for s in summaries.snapshot()), 30, "an eval episode", process=agent)
            items = summaries.snapshot()
            switch = next(i for i, s in enumerate(items) if s.mode == "eval")
            assert all(s.mode == "eval" for s in items[switch:])
            trained = items[switch - 1].training_episodes
            assert all(s.training_episodes == trained for s in items[switch:])  # frozen: no training
            assert get("mode").string_value == "eval"
        finally:
            agent.interrupt()
            env.interrupt()
