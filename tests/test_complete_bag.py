"""A bag in which every episode is whole, or says it is not (issue 29, item 4).

A test node plays the env and the agent towards a real eval_node: one whole episode, then an
EpisodeSummary whose last steps never come, and an episode cut off mid-way. Stopped with Ctrl-C,
the evaluator drains (bounded by drain_timeout), then lists both incomplete episodes in the bag
(rsrl_incomplete_episode metadata) and in its closing line; the summary of the incomplete one is
not written as a message. Killed with SIGKILL mid-episode, the cut bag has no summary without its
steps. `rsrl replay` shows the incomplete episodes as such in both cases.
Runtime: ~15 s on 2 shared cores.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest
from ros_support import spinning_node, start_node, wait_for

pytestmark = pytest.mark.ros

RUN_ID = 0x1234_5678_9ABC_DEF0


class FakeLoop:
    """Publishes EnvStep / Action / EpisodeSummary messages of one environment by hand."""

    def __init__(self, node):
        from rsrl_common.topics import ACTION, ENV_STEP, EPISODE_SUMMARY, STREAM_PUBLISH_QOS
        from rsrl_msgs.msg import Action, EnvStep, EpisodeSummary

        self.classes = EnvStep, Action, EpisodeSummary
        self.steps = node.create_publisher(EnvStep, ENV_STEP, STREAM_PUBLISH_QOS)
        self.actions = node.create_publisher(Action, ACTION, STREAM_PUBLISH_QOS)
        self.summaries = node.create_publisher(EpisodeSummary, EPISODE_SUMMARY, STREAM_PUBLISH_QOS)

    def step(self, episode, t, done=False):
        EnvStep, Action, _ = self.classes
        msg = EnvStep()
        msg.header.frame_id = "CartPole"
        msg.env_id, msg.episode, msg.step = [0], [episode], [t]
        msg.observation_size, msg.observation = 4, [0.01 * t, 0.0, 0.0, 0.0]
        msg.reward, msg.terminated, msg.truncated = [0.0 if t == 0 else 1.0], [done], [False]
        msg.episode_seed, msg.pole_length, msg.run_id = [1000 + episode], [0.5], RUN_ID
        self.steps.publish(msg)
        answer = Action()
        answer.env_id, answer.episode, answer.step, answer.action, answer.run_id = [0], [episode], [t], [t % 2], RUN_ID
        self.actions.publish(answer)

    def summary(self, episode, length):
        *_, EpisodeSummary = self.classes
        msg = EpisodeSummary()
        msg.env_id, msg.episode, msg.mode, msg.run_id = 0, episode, "eval", RUN_ID
        msg.episode_return, msg.length, msg.terminated, msg.pole_length = float(length), length, True, 0.5
        msg.algorithm = "scripted"
        self.summaries.publish(msg)


def _eval(tmp_path, bag_dir):
    return start_node("rsrl_eval_node", "eval_node", tmp_path, ros_args=[
        "-p", f"bag_dir:={bag_dir}", "-p", "drain_timeout:=1.0"])


def _play(tmp_path, ev, cut_at):
    """Episode 0 whole (5 steps); episode 1: steps 0-3 of 10 and its summary; episode 2: steps
    0..cut_at of an episode still running."""
    with spinning_node("fake_loop") as node:
        loop = FakeLoop(node)
        wait_for(lambda: loop.steps.get_subscription_count() and loop.summaries.get_subscription_count(),
                 30, "the evaluator's subscriptions", process=ev)
        time.sleep(0.3)
        for t in range(6):
            loop.step(0, t, done=t == 5)
        loop.summary(0, 5)
        for t in range(4):
            loop.step(1, t)
        loop.summary(1, 10)
        for t in range(cut_at + 1):
            loop.step(2, t)
        wait_for(lambda: "first EnvStep recorded" in ev.output, 10, "the recording", process=ev)
        time.sleep(1.0)


def _replay(bag, tmp_path):
    done = subprocess.run([sys.executable, "-m", "rsrl_bringup.cli", "replay", str(bag), "-o",
                           str(tmp_path / "replay.rrd")], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stdout + done.stderr
    return done.stdout


def test_an_incomplete_episode_is_listed_never_written_as_whole(tmp_path):
    from rsrl_eval_node.bag_reader import read_bag

    bag_dir = tmp_path / "bags"
    ev = _eval(tmp_path, bag_dir)
    try:
        _play(tmp_path, ev, cut_at=2)
    finally:
        assert ev.interrupt() == 0, ev.output[-3000:]
    closing = next(line for line in ev.output.splitlines() if "closed " in line)
    assert "2 incomplete episode(s)" in closing, closing
    assert "env 0 episode 1 (eval): steps 4-10, actions 4-10 missing" in closing, closing
    assert "env 0 episode 2: steps after step 2, summary (cut off at the stop)" in closing, closing
    [bag] = sorted(bag_dir.glob("*.mcap"))
    contents = read_bag(bag)
    assert not contents.truncated
    assert contents.episodes[(RUN_ID, 0, 0)].summary is not None          # whole: written
    assert contents.episodes[(RUN_ID, 0, 1)].summary is None              # not as a message ...
    record = contents.incomplete[(RUN_ID, 0, 1)]                          # ... but listed, with it
    assert record["missing"].startswith("steps 4-10, actions 4-10") and record["episode_return"] == "10.0"
    assert contents.incomplete[(RUN_ID, 0, 2)]["missing"].startswith("steps after step 2")
    assert set(contents.incomplete) == {(RUN_ID, 0, 1), (RUN_ID, 0, 2)}
    assert contents.unfinished_episodes()[(RUN_ID, 0, 1)].startswith("incomplete: steps 4-10")
    out = _replay(bag, tmp_path)
    assert "incomplete episode: env 0 episode 1: steps 4-10, actions 4-10" in out, out
    assert "incomplete episode: env 0 episode 2: steps after step 2" in out, out


def test_a_killed_evaluator_leaves_no_summary_without_its_steps(tmp_path):
    from rsrl_eval_node.bag_reader import read_bag

    bag_dir = tmp_path / "bags"
    ev = _eval(tmp_path, bag_dir)
    try:
        _play(tmp_path, ev, cut_at=6)
    finally:
        os.killpg(ev.popen.pid, signal.SIGKILL)
        ev.popen.wait(10)
    [bag] = sorted(bag_dir.glob("*.mcap"))
    contents = read_bag(bag)
    assert contents.truncated
    assert contents.episodes[(RUN_ID, 0, 0)].summary is not None
    assert contents.episodes[(RUN_ID, 0, 1)].summary is None   # held back: its steps never came
    out = _replay(bag, tmp_path)
    assert "1 complete episode(s), 1 cut off (env 0 episode 2: 7 steps), 1 abandoned" in out, out
