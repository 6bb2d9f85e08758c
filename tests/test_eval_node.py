"""eval_node against a real env_node process and a scripted agent of the test (no agent node).

What the bag holds is read back with mcap's own readers (mcap.reader + mcap_ros2's decoder) and
compared with the EpisodeSummary messages the scripted agent published. The graph runs under a
namespace in one test, so the bag must carry the resolved topic names.
Runtime: about 40 s on 2 shared cores (process start-up dominates).
"""
from __future__ import annotations

import json
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from ros_support import spinning_node, start_node, wait_for

pytestmark = pytest.mark.ros


# ----------------------------------------------------------------------------- the test's agent
class ScriptedAgent:
    """Answers every EnvStep entry with a seeded random action and publishes EpisodeSummary.

    mode_of(summary_index) says "train" or "eval" for the n-th finished episode. ``resend_every``
    > 0: the first delivery of step 3 of every such episode is ignored (as if lost), so the env
    node republishes it; the republished step is then answered twice (a retrying agent), so the
    evaluator sees duplicate steps and duplicate actions. ``pause()`` stops answering once an
    entry at step ``pause_at_step`` arrives (mid-episode); ``resume()`` answers it.
    """

    def __init__(self, node, mode_of=lambda i: "eval", seed=0, resend_every=0):
        from rsrl_common.topics import ACTION, ENV_STEP, EPISODE_SUMMARY, STREAM_QOS
        from rsrl_msgs.msg import Action, EnvStep, EpisodeSummary

        self.node, self.mode_of, self.resend_every = node, mode_of, resend_every
        self.rng = np.random.default_rng(seed)
        self.lock = threading.Lock()
        self.summaries: list[dict] = []
        self.returns: dict[tuple, float] = {}
        self.discounted: dict[tuple, float] = {}
        self.seen: set = set()           # (env, episode, step) delivered at least once
        self.ignored: set = set()
        self.actions: dict[tuple, int] = {}
        self.pause_requested = False
        self.paused_msg = None
        self.pause_at_step = 5
        self.gate = threading.Event()
        self._Action, self._EpisodeSummary = Action, EpisodeSummary
        self.action_pub = node.create_publisher(Action, ACTION, STREAM_QOS)
        self.summary_pub = node.create_publisher(EpisodeSummary, EPISODE_SUMMARY, STREAM_QOS)
        node.create_subscription(EnvStep, ENV_STEP, self.on_step, STREAM_QOS)

    @property
    def eval_summaries(self):
        with self.lock:
            return [s for s in self.summaries if s["mode"] == "eval"]

    def pause(self):
        self.pause_requested = True
        wait_for(lambda: self.paused_msg is not None, 30, "the agent to pause mid-episode")

    def resume(self):
        msg, self.paused_msg, self.pause_requested = self.paused_msg, None, False
        if msg is not None:
            self.on_step(msg)

    def on_step(self, msg):
        if self.paused_msg is not None or not self.gate.is_set():
            return
        if self.pause_requested and any(int(s) == self.pause_at_step for s in msg.step):
            self.paused_msg = msg
            return
        answers, lost, repeat = [], False, 1
        for i, (env_id, episode, step) in enumerate(zip(msg.env_id, msg.episode, msg.step)):
            key = (int(env_id), int(episode), int(step))
            if key in self.seen:  # a republished step: answer it again, count nothing twice
                repeat = 2 if key in self.ignored else repeat
                answers.append((key, self.actions[key]))
                continue
            self.seen.add(key)
            reward = float(msg.reward[i])
            ep_key = key[:2]
            self.returns[ep_key] = self.returns.get(ep_key, 0.0) + reward
            self.discounted[ep_key] = (self.discounted.get(ep_key, 0.0)
                                       + 0.99 ** max(key[2] - 1, 0) * reward)
            if msg.terminated[i] or msg.truncated[i]:
                self._summarise(msg, i, ep_key, key[2], bool(msg.terminated[i]))
            self.actions[key] = int(self.rng.integers(2))
            answers.append((key, self.actions[key]))
            if self.resend_every and key[2] == 3 and key[1] % self.resend_every == 0:
                self.ignored.add(key)
                lost = True  # as if this delivery were lost: the env node resends it
        if lost:
            return
        action = self._Action()
        action.header.stamp = self.node.get_clock().now().to_msg()
        action.env_id = [k[0] for k, _ in answers]
        action.episode = [k[1] for k, _ in answers]
        action.step = [k[2] for k, _ in answers]
        action.action = [a for _, a in answers]
        action.run_id = msg.run_id  # as the agent node does: the run of the step answered
        for _ in range(repeat):
            self.action_pub.publish(action)

    def start_when_evaluator_listens(self, evaluator):
        """Answer nothing until the evaluator has recorded the env's (republished) step 0 and
        its subscriptions are in the graph, so it records every episode from its first step."""
        from rsrl_common.topics import ACTION, ENV_STEP, EPISODE_SUMMARY

        node = self.node
        wait_for(lambda: "first EnvStep recorded" in evaluator.output, 30,
                 "the evaluator's first recorded step", process=evaluator)
        wait_for(lambda: node.count_subscribers(ENV_STEP) >= 2 and node.count_subscribers(ACTION) >= 2
                 and node.count_subscribers(EPISODE_SUMMARY) >= 1, 30, "the evaluator's subscriptions")
        time.sleep(0.2)  # let our publishers' matching complete on the evaluator's side too
        self.gate.set()

    def _summarise(self, msg, i, ep_key, length, terminated):
        with self.lock:
            mode = self.mode_of(len(self.summaries))
            summary = dict(run_id=int(msg.run_id), env_id=ep_key[0], episode=ep_key[1], mode=mode,
                           episode_return=self.returns[ep_key],
                           discounted_return=self.discounted[ep_key], length=length,
                           terminated=terminated, pole_length=float(msg.pole_length[i]),
                           algorithm="scripted", beta=-0.5, training_episodes=0)
            self.summaries.append(summary)
        out = self._EpisodeSummary(**summary)
        out.header.stamp = self.node.get_clock().now().to_msg()
        self.summary_pub.publish(out)


class ReportListener:
    def __init__(self, node):
        from rsrl_common.topics import RISK_REPORT
        from rsrl_msgs.msg import RiskReport

        self.reports = []
        node.create_subscription(RiskReport, RISK_REPORT, self.reports.append, 10)

    def covers(self, n_eval: int) -> bool:
        """The latest report counts exactly n_eval episodes."""
        return bool(self.reports) and sum(r.num_episodes for r in self.reports[-1].rows) == n_eval


# ----------------------------------------------------------------------------- helpers
def env_node(tmp_path, *params, ns=None, name="env_node"):
    args = ["-p", "mode:=lockstep", "-p", "resend_period:=0.05", *params]
    if ns:
        args += ["-r", f"__ns:={ns}"]
    return start_node("rsrl_env_node", "env_node", tmp_path, ros_args=args, name=name)


def eval_node(tmp_path, bag_dir, *params, ns=None, name="eval_node"):
    args = ["-p", f"bag_dir:={bag_dir}", "-p", "report_period:=0.1", *params]
    if ns:
        args += ["-r", f"__ns:={ns}"]
    return start_node("rsrl_eval_node", "eval_node", tmp_path, ros_args=args, name=name)


def call_trigger(node, service, process, attempts=10):
    """Call a std_srvs/Trigger service, re-sending if unanswered: right after a SIGKILL the
    dead server is still in the graph for a while and a first request may go only to it."""
    from std_srvs.srv import Trigger

    client = node.create_client(Trigger, service)
    try:
        assert client.wait_for_service(timeout_sec=30), process.output
        for _ in range(attempts):
            future = client.call_async(Trigger.Request())
            try:
                wait_for(future.done, 2, f"the {service} answer", process=process)
                return future.result()
            except AssertionError:
                if not process.alive():
                    raise
                client.remove_pending_request(future)
        raise AssertionError(f"no answer from {service}:\n{process.output[-3000:]}")
    finally:
        node.destroy_client(client)


def finished_on_disk(path):
    from rsrl_eval_node.bag_reader import read_bag

    contents = read_bag(path)
    return {k for k, ep in contents.episodes.items() if ep.finished and ep.summary is not None}


def set_parameter(node, target, name, value):
    """One parameter through the node's set_parameters service (what `ros2 param set` calls)."""
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient

    client = AsyncParameterClient(node, target)
    assert client.wait_for_services(timeout_sec=30)
    future = client.set_parameters([Parameter(name, value=value)])
    wait_for(future.done, 10, f"the answer to setting {name}")
    return future.result().results[0]


def bag_files(bag_dir: Path):
    return sorted(bag_dir.glob("*.mcap"))


def read_with_mcap(path: Path, seeking: bool = True):
    """(topic, schema name, decoded message) of every message, with mcap's own readers."""
    from mcap.reader import NonSeekingReader, make_reader
    from mcap_ros2.decoder import DecoderFactory

    with open(path, "rb") as f:
        reader = (make_reader(f, decoder_factories=[DecoderFactory()]) if seeking else
                  NonSeekingReader(f, decoder_factories=[DecoderFactory()]))
        out = []
        for schema, channel, _, decoded in reader.iter_decoded_messages():
            out.append((channel.topic, schema.name, decoded))
        return out


def episodes_from(messages, env_step_topic="/env/step"):
    """{(env, episode): {"steps": [...], "rewards": [...], "lengths": {...}, "done": flag}}."""
    episodes = {}
    for topic, schema, msg in messages:
        if schema != "rsrl_msgs/msg/EnvStep":
            continue
        assert topic == env_step_topic
        for i, env_id in enumerate(msg.env_id):
            ep = episodes.setdefault((env_id, msg.episode[i]),
                                     {"steps": [], "rewards": [], "lengths": set(), "done": None})
            ep["steps"].append(msg.step[i])
            ep["rewards"].append(msg.reward[i])
            ep["lengths"].add(msg.pole_length[i])
            if msg.terminated[i] or msg.truncated[i]:
                ep["done"] = "terminated" if msg.terminated[i] else "truncated"
    return episodes


def check_episodes_match_summaries(episodes, summaries):
    for s in summaries:
        ep = episodes[(s["env_id"], s["episode"])]
        assert ep["steps"] == list(range(s["length"] + 1)), (s, ep["steps"])  # once each, in order
        assert sum(ep["rewards"]) == pytest.approx(s["episode_return"], abs=1e-12)
        assert ep["done"] == ("terminated" if s["terminated"] else "truncated")
        assert ep["lengths"] == {s["pole_length"]}


# ----------------------------------------------------------------------------- tests
def test_bag_holds_exactly_the_reported_episodes_under_a_namespace(tmp_path):
    """Two envs, train and eval episodes, republished steps: the closed bag is exact."""
    bag_dir = tmp_path / "bags"
    ns = "/t1"
    env = env_node(tmp_path, "-p", "max_episode_steps:=25", "-p", "num_envs:=2", ns=ns)
    ev = eval_node(tmp_path, bag_dir, ns=ns)
    try:
        with spinning_node("scripted_agent", ns) as node:
            agent = ScriptedAgent(node, mode_of=lambda i: "train" if i % 3 == 2 else "eval",
                                  resend_every=4)
            listener = ReportListener(node)
            agent.start_when_evaluator_listens(ev)
            wait_for(lambda: len(agent.summaries) >= 14, 90, "14 finished episodes", process=ev)
            agent.pause()
            n_eval = len(agent.eval_summaries)
            wait_for(lambda: listener.covers(n_eval), 30, "a report over every eval episode",
                     process=ev)
            summaries = list(agent.summaries)
            assert ev.interrupt() == 0, ev.output[-3000:]
    finally:
        ev.interrupt()
        env.interrupt()

    [bag] = bag_files(bag_dir)
    assert f"recording to {bag}" in ev.output
    messages = read_with_mcap(bag)  # seeking reader: needs the summary of a cleanly closed bag
    topics = {(topic, schema) for topic, schema, _ in messages}
    assert {("/t1/env/step", "rsrl_msgs/msg/EnvStep"), ("/t1/agent/action", "rsrl_msgs/msg/Action"),
            ("/t1/agent/episode", "rsrl_msgs/msg/EpisodeSummary"),
            ("/t1/eval/risk_report", "rsrl_msgs/msg/RiskReport"),
            ("/t1/joint_states", "sensor_msgs/msg/JointState")} <= topics   # the env node's own

    episodes = episodes_from(messages, "/t1/env/step")
    check_episodes_match_summaries(episodes, summaries)
    finished = {k for k, ep in episodes.items() if ep["done"]}
    assert finished == {(s["env_id"], s["episode"]) for s in summaries}
    recorded = [(m.env_id, m.episode, m.mode, m.episode_return) for _, schema, m in messages
                if schema == "rsrl_msgs/msg/EpisodeSummary"]
    assert recorded == [(s["env_id"], s["episode"], s["mode"], s["episode_return"])
                        for s in summaries]
    # Actions: one per (env, episode, step) although the agent sent some twice.
    action_keys = [(env_id, m.episode[i], m.step[i]) for _, schema, m in messages
                   if schema == "rsrl_msgs/msg/Action" for i, env_id in enumerate(m.env_id)]
    assert len(action_keys) == len(set(action_keys))

    report = json.loads(bag.with_suffix(".json").read_text())
    assert report["duplicate_steps_dropped"] > 0 and report["duplicate_actions_dropped"] > 0
    assert report["env_steps_missed"] == 0
    assert report["train_episodes_seen"] == len(summaries) - n_eval > 0
    by_length = {}
    for s in summaries:
        if s["mode"] == "eval":
            by_length.setdefault(s["pole_length"], []).append(s["episode_return"])
    assert [r["pole_length"] for r in report["rows"]] == sorted(by_length) == [0.5]
    [row] = report["rows"]
    assert row["num_episodes"] == n_eval
    assert row["mean"] == pytest.approx(np.mean(by_length[0.5]))
    assert bag.with_suffix(".csv").read_text().count("\n") == 2
    assert "| pole length |" in bag.with_suffix(".md").read_text()


def test_sigkill_loses_only_the_episode_in_progress_and_restart_writes_a_new_bag(tmp_path):
    from rsrl_eval_node.bag_reader import read_bag

    bag_dir = tmp_path / "bags"
    env = env_node(tmp_path, "-p", "max_episode_steps:=20")
    ev = eval_node(tmp_path, bag_dir)
    ev2 = None
    try:
        with spinning_node("scripted_agent") as node:
            agent = ScriptedAgent(node, seed=1)
            listener = ReportListener(node)
            agent.start_when_evaluator_listens(ev)
            wait_for(lambda: len(agent.summaries) >= 6, 60, "6 finished episodes", process=ev)
            agent.pause()  # mid-episode: step 5 of the next episode is unanswered
            summaries = list(agent.summaries)
            [first] = bag_files(bag_dir)
            # The evaluator may lag the loop a little; wait until it has flushed every finished
            # episode (it does so at each episode end: no close, no chunk size limit needed).
            wait_for(lambda: finished_on_disk(first) >= {(s["run_id"], s["env_id"], s["episode"]) for s in summaries},
                     30, "every finished episode on disk", process=ev)
            ev.kill()
            first_bytes = first.read_bytes()

            contents = read_bag(first)
            assert contents.truncated  # no footer: the writer never closed it
            for s in summaries:
                ep = contents.episodes[(s["run_id"], s["env_id"], s["episode"])]
                assert ep.finished and ep.summary is not None
                assert ep.steps == list(range(s["length"] + 1))
                assert ep.episode_return == pytest.approx(s["episode_return"], abs=1e-12)
                assert ep.summary["episode_return"] == s["episode_return"]
            assert {k for k, ep in contents.episodes.items() if ep.finished} == {
                (s["run_id"], s["env_id"], s["episode"]) for s in summaries}
            # mcap's own streaming reader gets the same finished episodes up to the cut.
            try:
                messages = read_with_mcap(first, seeking=False)
            except Exception:  # the cut-off tail; NonSeekingReader raises there
                messages = None
            if messages is not None:
                check_episodes_match_summaries(episodes_from(messages), summaries)

            ev2 = eval_node(tmp_path, bag_dir, name="eval_node_restarted")
            wait_for(lambda: len(bag_files(bag_dir)) == 2, 30, "the restarted evaluator's bag",
                     process=ev2)
            answer = call_trigger(node, "eval/start_sweep", ev2)
            assert not answer.success and "sweep_pole_lengths" in answer.message

            # The env node republishes the held step 5 until the new evaluator has it.
            wait_for(lambda: "first EnvStep recorded" in ev2.output, 30,
                     "the restarted evaluator's first step", process=ev2)
            agent.resume()
            wait_for(lambda: len(agent.summaries) >= len(summaries) + 2, 60,
                     "2 more episodes", process=ev2)
            agent.pause()
            new = agent.summaries[len(summaries):]
            wait_for(lambda: listener.covers(len(new)), 30, "the restarted evaluator's report",
                     process=ev2)
            assert ev2.interrupt() == 0, ev2.output[-3000:]
    finally:
        ev.kill()
        if ev2 is not None:
            ev2.interrupt()
        env.interrupt()

    assert first.read_bytes() == first_bytes  # the old bag is never touched again
    second = [p for p in bag_files(bag_dir) if p != first]
    assert len(second) == 1
    later = read_bag(second[0])
    assert not later.truncated
    assert set(later.episodes).isdisjoint({(s["run_id"], s["env_id"], s["episode"]) for s in summaries})
    assert {k for k, ep in later.episodes.items() if ep.finished} == {
        (s["run_id"], s["env_id"], s["episode"]) for s in new}
    # The episode held at the kill continues in the new bag from where the new evaluator joined.
    held = (summaries[-1]["run_id"], 0, summaries[-1]["episode"] + 1)
    assert later.episodes[held].steps[0] == 5 and later.episodes[held].finished


def test_sweep_reports_one_row_per_length_from_episodes_that_ran_with_it(tmp_path):
    bag_dir = tmp_path / "bags"
    lengths = [0.3, 0.5, 0.7]
    env = env_node(tmp_path, "-p", "max_episode_steps:=15", "-p", "pole_length:=0.45")
    ev = eval_node(tmp_path, bag_dir, "-p", "sweep_pole_lengths:=[0.3, 0.5, 0.7]",
                   "-p", "sweep_episodes:=4", "-p", "sweep_autostart:=true",
                   "-p", "exit_when_done:=true")
    try:
        with spinning_node("scripted_agent") as node:
            agent = ScriptedAgent(node, mode_of=lambda i: "train" if i % 5 == 4 else "eval", seed=2)
            listener = ReportListener(node)
            agent.start_when_evaluator_listens(ev)
            wait_for(lambda: not ev.alive(), 120, "the sweep to finish and the evaluator to exit")
            assert ev.popen.returncode == 0, ev.output[-3000:]
            wait_for(lambda: listener.covers(12), 10, "the final report")
            reports_seen = list(listener.reports)
            # restore_pole_length: the env is back at the length it had before the sweep
            from rcl_interfaces.srv import GetParameters
            client = node.create_client(GetParameters, "/rsrl_env/get_parameters")
            future = client.call_async(GetParameters.Request(names=["pole_length"]))
            wait_for(future.done, 10, "the env's pole_length")
            assert future.result().values[0].double_value == 0.45
    finally:
        ev.interrupt()
        env.interrupt()
    assert "pole_length set back to 0.45 m" in ev.output

    final = reports_seen[-1]
    assert [r.pole_length for r in final.rows] == lengths
    assert [r.num_episodes for r in final.rows] == [4, 4, 4]
    assert list(final.alphas) == [0.1, 0.9] and final.algorithm == "scripted"
    # The level reports came one after another: 1 row, then 2, then 3.
    row_counts = [len(r.rows) for r in reports_seen]
    assert row_counts == sorted(row_counts) and {1, 2, 3} <= set(row_counts)

    [bag] = bag_files(bag_dir)
    report = json.loads(bag.with_name(bag.stem + ".sweep-1.json").read_text())
    assert report["sweep"]["status"] == "done" and report["sweep"]["number"] == 1
    assert [(r["pole_length"], r["num_episodes"]) for r in report["rows"]] == [
        (0.3, 4), (0.5, 4), (0.7, 4)]
    # The cumulative table keeps every eval episode, the ones outside the sweep too (0.45 m).
    everything = json.loads(bag.with_suffix(".json").read_text())
    counts = {r["pole_length"]: r["num_episodes"] for r in everything["rows"]}
    assert counts.get(0.45, 0) >= 1 and all(counts[length] >= 4 for length in lengths)
    assert everything["num_episodes"] == everything["eval_episodes_seen"] > report["num_episodes"]
    assert [s["status"] for s in everything["sweeps"]] == ["done"]
    assert (bag.stat().st_mode & 0o777) == (bag.with_suffix(".json").stat().st_mode & 0o777)
    for row, msg_row in zip(report["rows"], final.rows):
        assert row["mean"] == pytest.approx(msg_row.mean)
        assert row["cvar"] == pytest.approx(list(msg_row.cvar))
    # Every counted episode ran entirely with its row's length, as the bag shows step by step.
    episodes = episodes_from(read_with_mcap(bag))
    for row in report["rows"]:
        assert len(row["episodes"]) == 4
        for _run_id, env_id, episode in row["episodes"]:  # (run_id, env_id, episode)
            assert episodes[(env_id, episode)]["lengths"] == {row["pole_length"]}
    # Episodes at the start length 0.45 (before the sweep reached the env) and the one in
    # flight at each change are in the bag but in no row.
    assert any(ep["lengths"] == {0.45} and ep["done"] for ep in episodes.values())
    assert "sweep 1 done" in ev.output and "| pole length |" in ev.output


def test_start_sweep_service_and_a_refused_length(tmp_path):
    bag_dir = tmp_path / "bags"
    ev = eval_node(tmp_path, bag_dir, "-p", "sweep_pole_lengths:=[0.4, 99.0]",
                   "-p", "sweep_episodes:=2", "-p", "exit_when_done:=true")
    env = None
    try:
        with spinning_node("scripted_agent") as node:
            agent = ScriptedAgent(node, seed=3)
            # Before the env runs: the evaluator cannot know its length range yet (once it has
            # seen a step, 99 m is refused at the start: test_ros2_cli), so the env refuses it.
            answers = [call_trigger(node, "eval/start_sweep", ev) for _ in range(2)]
            env = env_node(tmp_path, "-p", "max_episode_steps:=10")
            refusals = {name: set_parameter(node, "rsrl_eval", name, value) for name, value in (
                ("alphas", [0.1, 1.5]), ("sweep_pole_lengths", [0.3, 0.3]),
                ("bag_dir", "/elsewhere"), ("report_period", 0.0), ("env_node", "9 bad"))}
            accepted = [set_parameter(node, "rsrl_eval", "sweep_pole_lengths", [1, 2]),  # integers,
                        set_parameter(node, "rsrl_eval", "report_period", 1)]  # as ros2 param set sends
            agent.start_when_evaluator_listens(ev)
            wait_for(lambda: not ev.alive(), 60, "the evaluator to stop on the refusal")
    finally:
        ev.interrupt()
        if env is not None:
            env.interrupt()

    for name, result in refusals.items():
        assert not result.successful and result.reason, name
    assert "(0, 1]" in refusals["alphas"].reason and "twice" in refusals["sweep_pole_lengths"].reason
    for result in accepted:  # the lengths are for the next sweep; the running one keeps its own
        assert result.successful, result.reason
    assert answers[0].success, answers[0].message
    assert not answers[1].success and "already running" in answers[1].message
    assert ev.popen.returncode == 1
    assert "refused pole_length 99 m" in ev.output
    assert "range" in ev.output.split("refused pole_length 99 m", 1)[1]  # the env's reason
    [bag] = bag_files(bag_dir)
    report = json.loads(bag.with_name(bag.stem + ".sweep-1.json").read_text())
    assert report["sweep"]["status"] == "failed" and "99" in report["sweep"]["error"]
    assert [(r["pole_length"], r["num_episodes"]) for r in report["rows"]] == [(0.4, 2)]


class PendulumAgent(ScriptedAgent):
    """ScriptedAgent for Pendulum: a small seeded torque in Action.action_values, and summaries
    that carry the episode's parameter_names/parameter_values (as the env stamped them)."""

    def on_step(self, msg):
        if not self.gate.is_set():
            return
        names = list(msg.parameter_names)
        values = np.asarray(msg.parameter_values).reshape(len(msg.env_id), -1) if names else None
        answers = []
        for i, (env_id, episode, step) in enumerate(zip(msg.env_id, msg.episode, msg.step)):
            key = (int(env_id), int(episode), int(step))
            if key not in self.seen:
                self.seen.add(key)
                ep_key = key[:2]
                self.returns[ep_key] = self.returns.get(ep_key, 0.0) + float(msg.reward[i])
                self.discounted[ep_key] = self.discounted.get(ep_key, 0.0) + float(msg.reward[i])
                if msg.terminated[i] or msg.truncated[i]:
                    self._summarise(msg, i, ep_key, key[2], bool(msg.terminated[i]))
                    with self.lock:
                        self.summaries[-1]["parameters"] = dict(zip(names, values[i].tolist()))
                self.actions[key] = float(self.rng.uniform(-0.5, 0.5))
            answers.append((key, self.actions[key]))
        action = self._Action()
        action.env_id = [k[0] for k, _ in answers]
        action.episode = [k[1] for k, _ in answers]
        action.step = [k[2] for k, _ in answers]
        action.action_values = [a for _, a in answers]
        action.run_id = msg.run_id
        self.action_pub.publish(action)

    def _summarise(self, msg, i, ep_key, length, terminated):
        names = list(msg.parameter_names)
        row = list(np.asarray(msg.parameter_values).reshape(len(msg.env_id), -1)[i]) if names else []
        with self.lock:
            summary = dict(run_id=int(msg.run_id), env_id=ep_key[0], episode=ep_key[1], mode="eval",
                           episode_return=self.returns[ep_key], discounted_return=self.discounted[ep_key],
                           length=length, terminated=terminated, pole_length=float(msg.pole_length[i]),
                           algorithm="scripted", beta=0.0, training_episodes=0)
            self.summaries.append(summary)
        out = self._EpisodeSummary(**summary, parameter_names=names, parameter_values=[float(v) for v in row])
        out.header.stamp = self.node.get_clock().now().to_msg()
        self.summary_pub.publish(out)


def test_sweep_of_pendulum_mass_reports_each_value_in_kg_and_restores_it(tmp_path):
    """sweep_parameter:=m over sweep_values [0.8, 1.2] on a Pendulum env node: per level the
    evaluator sets m, resets, counts 3 episodes whose summary carries that m, labels the rows
    `m [kg]`, and sets m back to the 1.3 kg it had before."""
    bag_dir = tmp_path / "bags"
    env = env_node(tmp_path, "-p", "env:=Pendulum", "-p", "max_episode_steps:=10", "-p", "m:=1.3")
    ev = eval_node(tmp_path, bag_dir, "-p", "sweep_parameter:=m", "-p", "sweep_values:=[0.8,1.2]",
                   "-p", "sweep_episodes:=3", "-p", "sweep_autostart:=true", "-p", "exit_when_done:=true")
    try:
        with spinning_node("pendulum_agent") as node:
            agent = PendulumAgent(node, seed=4)
            listener = ReportListener(node)
            agent.start_when_evaluator_listens(ev)
            wait_for(lambda: not ev.alive(), 120, "the sweep to finish and the evaluator to exit")
            assert ev.popen.returncode == 0, ev.output[-3000:]
            wait_for(lambda: listener.covers(6), 10, "the final report")
            final = listener.reports[-1]
            from rcl_interfaces.srv import GetParameters
            client = node.create_client(GetParameters, "/rsrl_env/get_parameters")
            future = client.call_async(GetParameters.Request(names=["m"]))
            wait_for(future.done, 10, "the env's m")
            assert future.result().values[0].double_value == 1.3
    finally:
        ev.interrupt()
        env.interrupt()
    assert "m set back to 1.3 kg" in ev.output
    assert (final.parameter_name, final.parameter_unit) == ("m", "kg")
    assert [(r.parameter_value, r.num_episodes) for r in final.rows] == [(0.8, 3), (1.2, 3)]

    [bag] = bag_files(bag_dir)
    report = json.loads(bag.with_name(bag.stem + ".sweep-1.json").read_text())
    assert report["sweep"]["status"] == "done" and report["sweep"]["parameter"] == "m"
    assert (report["parameter_name"], report["parameter_unit"]) == ("m", "kg")
    assert [(r["parameter_value"], r["num_episodes"]) for r in report["rows"]] == [(0.8, 3), (1.2, 3)]
    # every counted episode ran with its row's m, as the agent's summaries say
    by_key = {(s["run_id"], s["env_id"], s["episode"]): s for s in agent.summaries}
    for row in report["rows"]:
        for key in row["episodes"]:
            assert by_key[tuple(key)]["parameters"]["m"] == row["parameter_value"]
    table = bag.with_name(bag.stem + ".sweep-1.md").read_text()
    assert "| m [kg] |" in table and "Evaluation returns by m [kg]: 6 episodes" in table
    print(table)
