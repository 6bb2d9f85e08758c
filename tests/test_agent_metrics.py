"""agent/metrics over real DDS: published per update, recorded by the evaluator, replayed, in TensorBoard.

- R-AC (an update per step), metrics_every 1, 4 training episodes, with the evaluator recording and
  tensorboard_dir set: one AgentMetrics per update (updates 1..U, U = the steps of the episodes),
  each keyed to its episode's EpisodeSummary; the last one equals the metrics of the same agent
  trained in-process (local_loop, same seeds); the bag holds every one of them; `rsrl replay`
  plots them; the TensorBoard run holds each episode's return and the mean |TD error| of its
  messages.
- R-REINFORCE (an update per episode), metrics_every 2: only every second update is published;
  a bad metrics_every is refused and the old value kept.
Runtime: about 30 s on 2 shared cores.
"""
from __future__ import annotations

import threading

import numpy as np
import pytest
from ros_support import spinning_node, start_node, wait_for
from test_agent_node import CARTPOLE, Summaries, start_agent, start_env, train_in_process

pytestmark = pytest.mark.ros

RAC = dict(algorithm="r_ac", beta=-0.001, gamma=0.99, lr_actor=0.002, lr_critic=0.002, seed=5)
METRIC_FIELDS = ("actor_loss", "critic_loss", "td_error_abs", "entropy", "actor_grad_norm", "critic_grad_norm",
                 "log_weight_min", "log_weight_max", "lr_actor", "lr_critic")


class Metrics:
    """Collects the AgentMetrics messages of one namespace."""

    def __init__(self, node, namespace):
        from rsrl_common.topics import AGENT_METRICS, STREAM_QOS
        from rsrl_msgs.msg import AgentMetrics
        self.items, self._lock = [], threading.Lock()
        node.create_subscription(AgentMetrics, f"{namespace}/{AGENT_METRICS}", self._add, STREAM_QOS)

    def _add(self, msg):
        with self._lock:
            self.items.append(msg)

    def snapshot(self):
        with self._lock:
            return list(self.items)


def test_metrics_topic_bag_replay_and_tensorboard(tmp_path):
    from test_training_metrics import scalars

    from rsrl_agent_node.algorithms import METRIC_NAMES
    from rsrl_agent_node.training_metrics import SAMPLE_EVERY_STEP
    from rsrl_bringup import replay_metrics
    from rsrl_bringup.cli import main as rsrl
    from rsrl_common.topics import AGENT_METRICS, EPISODE_SUMMARY

    assert METRIC_NAMES == METRIC_FIELDS   # the message has a field per key of the core's interface
    ns, episodes, bag_dir, tb = "/metrics", 4, tmp_path / "bags", tmp_path / "tb"
    with spinning_node("metrics_listener") as node:
        summaries, metrics = Summaries(node, ns), Metrics(node, ns)
        ev = start_node("rsrl_eval_node", "eval_node", tmp_path, name="eval",
                        ros_args=["-p", f"bag_dir:={bag_dir}", "-r", f"__ns:={ns}"])
        env = agent = None
        try:
            wait_for(lambda: "recording to" in ev.output, 30, "the evaluator to start", process=ev)
            # The agent first, and the env only once this listener and the evaluator are seen on the
            # agent's topics: its 4 episodes take well under a second, and summaries published before
            # discovery are lost to a subscriber (CI: "timed out waiting for every episode summary").
            agent = start_agent(tmp_path, ns, **RAC, metrics_every=1, max_episodes=episodes, tensorboard_dir=str(tb))
            topics = [f"{ns}/{EPISODE_SUMMARY}", f"{ns}/{AGENT_METRICS}"]
            wait_for(lambda: all(node.count_publishers(t) >= 1 and node.count_subscribers(t) >= 2 for t in topics),
                     60, "the agent, this listener and the evaluator to discover each other", process=agent)
            env = start_env(tmp_path, ns, **dict(CARTPOLE, seed=RAC["seed"]))
            wait_for(lambda: agent.popen.poll() is not None, 120, f"the agent to train {episodes} episodes",
                     poll=0.2, process=env)
            assert agent.popen.returncode == 0, agent.output[-3000:]
            wait_for(lambda: len(summaries) >= episodes, 30, "every episode summary")
            updates = sum(s.length for s in summaries.snapshot())   # R-AC: one update per applied action
            wait_for(lambda: len(metrics.snapshot()) >= updates, 30, f"{updates} metrics messages")
            assert f"{updates} metrics" in agent.output   # the node's own count at shutdown
        finally:
            for process in (env, agent, ev):
                if process is not None:
                    process.interrupt()
    got, items = metrics.snapshot(), summaries.snapshot()
    assert [m.updates for m in got] == list(range(1, updates + 1))
    assert all(m.algorithm == "r_ac" and m.beta == RAC["beta"] and m.seed == RAC["seed"] for m in got)
    for name in METRIC_FIELDS:   # every key applies to R-AC
        assert np.isfinite([getattr(m, name) for m in got]).all(), name
    assert all(m.lr_actor == RAC["lr_actor"] and m.lr_critic == RAC["lr_critic"] for m in got)
    # keys: each message belongs to the episode with its (run_id, env_id, episode), in order
    by_key = {(s.run_id, s.env_id, s.episode): s for s in items}
    per_episode = [[m for m in got if (m.run_id, m.env_id, m.episode) == key] for key in by_key]
    assert [len(ms) for ms in per_episode] == [s.length for s in items]
    for ms, s in zip(per_episode, items):
        assert [m.training_episodes for m in ms] == [s.training_episodes - 1] * (s.length - 1) + [s.training_episodes]
    # the same agent in-process (the same run: test_agent_node's equivalence): the same last update
    _, in_process = train_in_process("r_ac", episodes, RAC["seed"],
                                     **{k: v for k, v in RAC.items() if k not in ("algorithm", "seed")})
    last = in_process.metrics
    for name in METRIC_FIELDS:
        assert getattr(got[-1], name) == pytest.approx(float(last[name][0]), rel=1e-12), name

    # the evaluator recorded every message; the replay reads and plots them
    [bag] = sorted(bag_dir.glob("*.mcap"))
    recorded = replay_metrics.read_metrics(bag)
    assert recorded["updates"].tolist() == list(range(1, updates + 1))
    np.testing.assert_array_equal(recorded["td_error_abs"], [m.td_error_abs for m in got])
    assert rsrl(["replay", str(bag), "-o", str(tmp_path / "replay.rrd")]) == 0
    assert (tmp_path / "replay.rrd").stat().st_size > 1000

    # TensorBoard: a point per episode, its return and the mean |delta| of its sampled updates
    # (R-AC: every SAMPLE_EVERY_STEP-th), the same values as the topic's messages of those updates
    run = tb / "cartpole" / "r_ac_beta-0.001_lr0.002_seed5"
    curves = scalars(run)
    assert curves["train/episode_return"] == [(s.training_episodes, s.episode_return) for s in items]
    sampled = [(s.training_episodes, [m.td_error_abs for m in ms if m.updates % SAMPLE_EVERY_STEP == 0])
               for ms, s in zip(per_episode, items)]
    expected = [(step, np.mean(tds)) for step, tds in sampled if tds]
    assert [step for step, _ in curves["metrics/td_error_abs"]] == [step for step, _ in expected]
    np.testing.assert_allclose([v for _, v in curves["metrics/td_error_abs"]], [v for _, v in expected], rtol=1e-6)


def test_metrics_every_decimates_and_a_bad_value_is_refused(tmp_path):
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient

    ns, episodes = "/metrics_every", 6
    with spinning_node("metrics_every_listener") as node:
        summaries, metrics = Summaries(node, ns), Metrics(node, ns)
        env = start_env(tmp_path, ns, **CARTPOLE)
        agent = start_agent(tmp_path, ns, algorithm="r_reinforce", beta=-0.1, lr_actor=0.01, seed=0, metrics_every=2,
                            max_episodes=episodes, after_training="eval")
        client = AsyncParameterClient(node, f"{ns}/rsrl_agent")
        try:
            wait_for(lambda: sum(s.mode == "eval" for s in summaries.snapshot()) >= 1, 60,
                     "training to end and an eval episode", process=agent)
            wait_for(lambda: len(metrics.snapshot()) >= episodes // 2, 10, "the metrics messages", process=agent)
            assert client.wait_for_services(timeout_sec=30), agent.output
            future = client.set_parameters([Parameter("metrics_every", value=-1)])
            wait_for(future.done, 10, "the parameter service", process=agent)
            result = future.result().results[0]
            assert not result.successful and "metrics_every" in result.reason, result.reason
            future = client.get_parameters(["metrics_every"])
            wait_for(future.done, 10, "the parameter service", process=agent)
            assert future.result().values[0].integer_value == 2
        finally:
            agent.interrupt()
            env.interrupt()
    got = metrics.snapshot()
    # R-REINFORCE updates once per training episode: updates 2, 4, 6 are published, eval adds none
    assert [m.updates for m in got] == [2, 4, 6]
    assert [m.training_episodes for m in got] == [2, 4, 6]
    train = {s.training_episodes: s for s in summaries.snapshot() if s.mode == "train"}
    assert all(m.episode == train[m.training_episodes].episode for m in got)
    assert all(np.isnan(m.critic_loss) and np.isnan(m.td_error_abs) and np.isfinite(m.entropy) for m in got)


def test_rsrl_launch_train_tensorboard_writes_the_agents_curves(tmp_path):
    from ros_support import Process, node_executable
    from test_training_metrics import scalars

    from rsrl_agent_node.algorithms.defaults import DEFAULTS

    tb = tmp_path / "tb"
    run = Process([node_executable("rsrl_bringup", "rsrl"), "launch", "train", "--algorithm", "r_ac", "--episodes", "5",
                   "--seed", "3", "--namespace", "/launch_tb", "--tensorboard", str(tb)], tmp_path / "rsrl.log")
    wait_for(lambda: not run.alive(), 120, "rsrl launch to finish 5 episodes", poll=0.2)
    assert run.popen.returncode == 0, run.output[-3000:]
    assert "tensorboard_dir:=" in run.output   # the agent's parameter, on its command line
    curves = scalars(tb / "cartpole" / f"r_ac_beta0_lr{DEFAULTS['r_ac']['lr_actor']:g}_seed3")
    assert [step for step, _ in curves["train/episode_return"]] == [1, 2, 3, 4, 5]
    # R-AC's metrics are sampled every 10th update: an episode without one has no metrics point
    steps = [step for step, _ in curves["metrics/entropy"]]
    assert len(steps) >= 3 and set(steps) <= {1, 2, 3, 4, 5}
    assert all(0.0 < value <= np.log(2) + 1e-6 for _, value in curves["metrics/entropy"])
    assert [step for step, _ in curves["metrics/critic_grad_norm"]] == steps
