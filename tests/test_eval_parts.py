"""The evaluator's plain-Python parts: SweepDriver transitions and the Reporter, without ROS.

A fake env answers the driver's service calls when the test says so; the Reporter publishes to
a list and writes its files to tmp_path. Runs in well under a second.
"""
from __future__ import annotations

import json

import pytest

from rsrl_eval_node.reporter import Reporter
from rsrl_eval_node.stream_keys import EpisodeKey
from rsrl_eval_node.sweep_driver import SweepDriver
from rsrl_eval_node.sweep_plan import level_seed

RUN = 77


class Log:
    def __init__(self):
        self.lines = []

    def _add(self, level, text, **_):
        self.lines.append((level, text))

    def debug(self, text, **kw): self._add("debug", text)
    def info(self, text, **kw): self._add("info", text)
    def warning(self, text, **kw): self._add("warning", text)
    def error(self, text, **kw): self._add("error", text)

    def text(self, level=None):
        return "\n".join(t for lv, t in self.lines if level in (None, lv))


class FakeEnv:
    """EnvServices whose calls wait in `calls` until the test answers them."""

    set_service_name, reset_service_name = "/rsrl_env/set_parameters", "/env/reset"

    def __init__(self, length=0.45, ready=True):
        self.length, self.is_ready, self.calls, self.names = length, ready, [], []

    def ready(self):
        return self.is_ready

    def get_parameter(self, name, done):
        self.names.append(name)
        self.calls.append(("get", None, done))

    def set_parameter(self, name, value, done):
        self.names.append(name)
        self.calls.append(("set", value, done))

    def reset(self, seed, done):
        self.calls.append(("reset", seed, done))

    def answer(self, *args):
        kind, value, done = self.calls.pop(0)
        if kind == "set" and not args:
            self.length = value
        done(*(args or {"get": (self.length, False), "set": (None, None), "reset": (None, RUN, {0: 10})}[kind]))
        return kind, value


@pytest.fixture
def sweep():
    class Harness:
        pass
    h = Harness()
    h.log, h.env, h.now, h.timers, h.exits, h.events = Log(), FakeEnv(), [0.0], [], [], []
    h.driver = SweepDriver(
        h.log, start_timer=lambda period, cb: h.timers.append(cb) or cb,
        cancel_timer=h.timers.remove, now=lambda: h.now[0], env_timeout=lambda: 5.0,
        exit_when_done=lambda: True, request_exit=h.exits.append,
        started=lambda plan: h.events.append("started"),
        level_done=lambda plan: h.events.append(f"level {plan.level}"),
        sweep_done=lambda plan: h.events.append("done"),
        sweep_failed=lambda plan: h.events.append("failed"))
    h.start = lambda lengths=(0.3, 0.5), **kw: h.driver.start(lengths, 2, 4, lambda: h.env, **kw)
    return h


def finish_level(h, length, episode=10):
    for n in range(2):
        h.driver.episode(length, 1.0 + n, EpisodeKey(RUN, 0, episode + n))


def test_sweep_reads_sets_resets_counts_and_restores(sweep):
    ok, message = sweep.start()
    assert ok and "2 pole lengths" in message and sweep.events == ["started"]
    assert sweep.env.answer() == ("get", None)           # the length to set back afterwards
    assert sweep.env.answer() == ("set", 0.3)
    assert sweep.env.answer() == ("reset", level_seed(4, 0))
    finish_level(sweep, 0.3)
    assert sweep.events == ["started", "level 1"]
    assert sweep.env.answer() == ("set", 0.5)
    assert sweep.env.answer() == ("reset", level_seed(4, 1))
    finish_level(sweep, 0.5)
    assert sweep.events[-1] == "done" and not sweep.driver.running
    assert sweep.env.answer() == ("set", 0.45)            # restore_pole_length
    assert sweep.exits == [0] and sweep.driver.plan.finished
    assert "pole_length set back to 0.45 m" in sweep.log.text("info")


def test_episodes_at_other_lengths_or_before_the_reset_do_not_count(sweep):
    sweep.start(restore=False)
    sweep.env.answer()                                    # set 0.3; the reset is not answered yet
    sweep.driver.episode(0.45, 5.0, EpisodeKey(RUN, 0, 3))  # the old length: never counted
    sweep.env.answer(None, RUN, {0: 10})                   # the reset: episodes from 10 on
    sweep.driver.episode(0.3, 5.0, EpisodeKey(RUN, 0, 9))  # started before the reset
    assert sweep.driver.plan.counted == 0
    finish_level(sweep, 0.3)
    assert sweep.events == ["started", "level 1"]


def test_a_refused_length_fails_the_sweep_and_exits_with_1(sweep):
    sweep.start()
    sweep.env.answer()                                    # get
    sweep.env.answer(None, "out of range")                # set refused
    assert sweep.events == ["started", "failed"] and sweep.driver.plan.failed
    assert "refused pole_length 0.3 m: out of range" in sweep.log.text("error")
    assert sweep.env.answer() == ("set", 0.45)            # still set back
    assert sweep.exits == [1]


def test_the_driver_waits_for_the_service_then_gives_up(sweep):
    sweep.env.is_ready = False
    assert sweep.start()[0]
    assert len(sweep.timers) == 1 and not sweep.env.calls
    sweep.now[0] = 5.1
    sweep.timers[0]()                                     # the wait timer fires past env_timeout
    assert not sweep.timers and sweep.driver.plan.failed and sweep.exits == [1]
    assert "no parameter service /rsrl_env/set_parameters after 5 s" in sweep.log.text("error")


@pytest.mark.parametrize("kwargs, why", [
    (dict(lengths=()), "no sweep lengths"),
    (dict(agent_mode="train"), "the agent is training"),
])
def test_start_is_refused(sweep, kwargs, why):
    ok, message = sweep.start(**kwargs)
    assert not ok and why in message and sweep.driver.plan is None


def test_a_second_start_is_refused_and_cancel_stops_the_sweep(sweep):
    sweep.start()
    ok, message = sweep.start()
    assert not ok and "already running" in message
    ok, message = sweep.driver.cancel()
    assert ok and "cancelled" in message and sweep.events == ["started", "failed"]
    assert sweep.driver.cancel() == (False, "no sweep is running")
    late = sweep.env.calls.pop(0)                         # the answer to the first get, too late
    late[2](0.45)
    assert not sweep.env.calls                            # nothing sent for a sweep that ended


def test_after_shutdown_nothing_is_sent_and_no_exit_requested(sweep):
    sweep.env.is_ready = False
    sweep.start()
    sweep.driver.shutdown()
    assert not sweep.timers
    sweep.driver.finish(failed=False)
    assert sweep.exits == []


# --- Reporter ---------------------------------------------------------------------------------
def summary(mode="eval", episode_return=10.0, pole_length=0.5, episode=0):
    return dict(mode=mode, episode_return=episode_return, pole_length=pole_length, algorithm="r_ac",
                beta=-0.5, run_id=RUN, env_id=0, episode=episode)


@pytest.fixture
def reporter(tmp_path):
    published = []
    counts = {"runs": ["run-a"], "duplicate_steps_dropped": 1, "duplicate_actions_dropped": 2,
              "env_steps_missed": 3}
    r = Reporter((0.1, 0.9), Log(), bag_path=tmp_path / "rsrl_x.mcap", node_name="/rsrl_eval",
                 stream_counts=lambda: counts, publish=published.append)
    r.published = published
    return r


def test_reporter_counts_eval_episodes_by_length_and_only_them(reporter):
    for n, (mode, ret, length) in enumerate([("eval", 10.0, 0.5), ("train", 99.0, 0.5), ("eval", 20.0, 0.5),
                                             ("eval", float("nan"), 0.5), ("eval", 5.0, 0.3), ("odd", 1.0, 0.3)]):
        reporter.episode(summary(mode, ret, length, n), EpisodeKey(RUN, 0, n))
    assert reporter.episodes_seen == {"train": 1, "eval": 4} and reporter.agent_mode == "eval"
    assert reporter.algorithm == "r_ac" and reporter.beta == -0.5
    report = reporter.current_report()
    assert [(row.pole_length, row.summary.n) for row in report.rows] == [(0.3, 1), (0.5, 2)]
    assert report.info["eval_episodes_not_in_report"] == 1 and report.info["env_steps_missed"] == 3
    assert "not one of" in reporter.log.text("warning")


def test_reporter_publishes_only_after_a_change(reporter):
    reporter.publish_if_changed()
    assert reporter.published == []
    reporter.episode(summary(), EpisodeKey(RUN, 0, 4))
    reporter.publish_if_changed()
    reporter.publish_if_changed()
    [msg] = reporter.published
    assert [row.pole_length for row in msg.rows] == [0.5]
    assert list(msg.rows[0].counted_episode) == [4] and list(msg.rows[0].counted_run_id) == [RUN]


def test_reporter_files_sweep_and_cumulative(reporter, tmp_path):
    from rsrl_eval_node.sweep_plan import SweepPlan

    reporter.episode(summary(pole_length=0.45), EpisodeKey(RUN, 0, 0))   # outside the sweep
    plan = SweepPlan([0.5], 1)
    reporter.sweep_started(plan)
    plan.length_requested()
    key = EpisodeKey(RUN, 0, 1)
    reporter.episode(summary(episode=1), key)
    plan.count(0.5, 10.0, key)
    reporter.sweep_done(plan)
    sweep = json.loads((tmp_path / "rsrl_x.sweep-1.json").read_text())
    everything = json.loads((tmp_path / "rsrl_x.json").read_text())
    assert [r["pole_length"] for r in sweep["rows"]] == [0.5] and sweep["sweep"]["status"] == "done"
    assert [r["pole_length"] for r in everything["rows"]] == [0.45, 0.5]
    assert everything["source"] == "all eval episodes" and everything["runs"] == ["run-a"]
    assert list(everything)[-9:] == ["bag", "node", "runs", "eval_episodes_seen", "train_episodes_seen",
                                     "eval_episodes_not_in_report", "duplicate_steps_dropped",
                                     "duplicate_actions_dropped", "env_steps_missed"]
    assert "sweep 1 done" in reporter.log.text("info")
