"""The evaluator's plain-Python parts: SweepDriver transitions and the Reporter, without ROS.

A fake env answers the driver's service calls when the test says so; the Reporter publishes to
a list and writes its files to tmp_path. Runs in well under a second.
"""
from __future__ import annotations

import json

import numpy as np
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


# --- sweeping another physical parameter ------------------------------------------------------
def pendulum_summary(m, episode, episode_return=-100.0, mode="eval"):
    """A Pendulum EpisodeSummary as the env's parameters stamp it (pole_length is its `l`)."""
    return dict(summary(mode, episode_return, 1.0, episode), parameter_names=["m", "l", "g"],
                parameter_values=[m, 1.0, 10.0])


def test_sweep_of_a_named_parameter_sets_counts_and_restores_that_parameter(sweep):
    from rsrl_eval_node.sweep_plan import episode_parameters

    sweep.env.length = 1.0                                # the env's m before the sweep
    ok, message = sweep.start((0.8, 1.2), parameter="m", env_kind="Pendulum")
    assert ok and "2 values of m [0.8, 1.2] kg" in message, message
    assert sweep.env.answer() == ("get", None) and sweep.env.names[0] == "m"
    assert sweep.env.answer() == ("set", 0.8)
    sweep.env.answer()                                    # reset
    for n in range(2):
        # the same episode at the wrong mass, then one at the level's mass
        sweep.driver.episode(episode_parameters(pendulum_summary(1.0, 10 + n)), -5.0, EpisodeKey(RUN, 0, 10 + n))
    assert sweep.driver.plan.counted == 0
    for n in range(2):
        sweep.driver.episode(episode_parameters(pendulum_summary(0.8, 12 + n)), -5.0, EpisodeKey(RUN, 0, 12 + n))
    assert sweep.events == ["started", "level 1"]
    assert sweep.env.answer() == ("set", 1.2)
    sweep.env.answer()
    for n in range(2):
        sweep.driver.episode({"m": 1.2, "pole_length": 1.0}, -4.0, EpisodeKey(RUN, 0, 20 + n))
    assert sweep.events[-1] == "done"
    assert sweep.env.answer() == ("set", 1.0) and set(sweep.env.names) == {"m"}   # m set back
    assert "m set back to 1 kg (restore_pole_length)" in sweep.log.text("info")
    assert sweep.driver.plan.tally.returns_by_length() == {0.8: [-5.0, -5.0], 1.2: [-4.0, -4.0]}
    assert sweep.driver.plan.as_dict()["parameter"] == "m" and sweep.driver.plan.as_dict()["unit"] == "kg"


def test_a_pole_length_number_never_counts_in_a_sweep_of_another_parameter(sweep):
    sweep.start((0.8,), parameter="m", restore=False)
    sweep.env.answer()
    sweep.env.answer()
    sweep.driver.episode(0.8, 1.0, EpisodeKey(RUN, 0, 10))   # a pole length of 0.8 m, not m
    sweep.driver.episode({"pole_length": 0.8}, 1.0, EpisodeKey(RUN, 0, 11))
    assert sweep.driver.plan.counted == 0


@pytest.mark.parametrize("kwargs, why", [
    (dict(lengths=(0.8, 20.0), parameter="m", env_kind="Pendulum"),
     "sweep_values: m 20 kg is outside the valid range [0.1, 10] kg (the env node runs Pendulum)"),
    (dict(lengths=(0.5,), env_kind="Pendulum"), "Pendulum has no physical parameter 'pole_length'"),
    (dict(lengths=(2.5,), parameter="m", env_kind="InvertedPendulum"),
     "InvertedPendulum has no physical parameter 'm'; its parameters: pole_mass"),
    (dict(lengths=(), parameter="m"), "no sweep values: set the parameter sweep_values"),
    (dict(lengths=(9.0,), env_kind="CartPole"), "sweep_pole_lengths: pole length 9.0 m is outside"),
])
def test_start_is_refused_for_a_parameter_the_kind_lacks_or_a_value_out_of_its_range(sweep, kwargs, why):
    ok, message = sweep.start(**kwargs)
    assert not ok and why in message, message
    assert sweep.driver.plan is None and not sweep.env.calls


def test_a_parameter_the_env_node_has_not_declared_fails_the_sweep_before_setting_anything(sweep):
    assert sweep.start((0.8,), parameter="m")[0]          # kind unknown yet: the env node must say
    sweep.env.answer(None, True)                          # get: NOT_SET, no such parameter
    assert sweep.driver.plan.failed and sweep.events == ["started", "failed"]
    assert "the env node has no parameter m" in sweep.log.text("error")
    assert not sweep.env.calls and sweep.exits == [1]     # nothing set, nothing to restore


@pytest.mark.parametrize("parameter, values, lengths, expected", [
    ("pole_length", [], [0.3, 0.5], ([0.3, 0.5], None)),             # as before sweep_values came
    ("pole_length", [0.3, 0.5], [], ([0.3, 0.5], None)),
    ("m", [0.8, 1.2], [], ([0.8, 1.2], None)),
    ("gravity", [0.0, 9.81], [], ([0.0, 9.81], None)),               # 0 is a value, not a length
    ("m", [0.8], [0.8], (None, "both sweep_values and sweep_pole_lengths are set")),
    ("pole_length", [0.3], [0.3], (None, "both sweep_values and sweep_pole_lengths are set")),
    ("m", [], [0.8], (None, "sweep_pole_lengths is set but sweep_parameter is 'm'")),
    ("pole_length", [-0.3], [], (None, "sweep_values must hold positive lengths")),
    ("m", [0.8, 0.8], [], (None, "sweep_values lists 0.8 twice")),
    ("pole_length", [], [], (None, "no sweep lengths")),
])
def test_sweep_values_and_sweep_pole_lengths_resolve_to_one_list_or_a_refusal(parameter, values, lengths,
                                                                              expected):
    from rsrl_eval_node.sweep_plan import resolve_sweep_values

    got, reason = resolve_sweep_values(parameter, values, lengths)
    assert got == expected[0]
    assert (reason is None) == (expected[1] is None) and (expected[1] is None or expected[1] in reason), reason


def test_episode_parameters_come_from_names_and_values_and_pole_length_from_its_field():
    from rsrl_eval_node.sweep_plan import episode_parameters

    assert episode_parameters(pendulum_summary(0.8, 0)) == {"m": 0.8, "l": 1.0, "g": 10.0, "pole_length": 1.0}
    mujoco = dict(summary(pole_length=float("nan")), parameter_names=["pole_mass", "gravity"],
                  parameter_values=[7.5, 9.81])
    assert episode_parameters(mujoco) == {"pole_mass": 7.5, "gravity": 9.81}
    assert episode_parameters(summary(pole_length=0.4)) == {"pole_length": 0.4}   # no names: older agents
    decoded = dict(summary(pole_length=1.0), parameter_names=["m", "l", "g"],   # as rsrl_common.cdr decodes
                   parameter_values=np.array([0.8, 1.0, 10.0]))
    assert episode_parameters(decoded) == {"m": 0.8, "l": 1.0, "g": 10.0, "pole_length": 1.0}


def test_parameter_units_come_from_the_env_spec():
    from rsrl_eval_node.sweep_plan import check_parameter_name, parameter_unit

    assert [parameter_unit(p) for p in ("pole_length", "m", "pole_mass", "g")] == ["m", "kg", "kg", "m/s^2"]
    assert parameter_unit("friction") == ""                       # N (InvertedPendulum) or none (Hopper)
    assert parameter_unit("friction", "InvertedPendulum") == "N"
    assert check_parameter_name("pole_mass") is None
    assert "must name a physical parameter" in check_parameter_name("mass")


def test_reporter_keys_the_cumulative_report_by_the_swept_parameter(reporter, tmp_path):
    for n, m in enumerate([0.8, 1.2, 0.8]):
        reporter.episode(pendulum_summary(m, n, episode_return=-10.0 * (n + 1)), EpisodeKey(RUN, 0, n))
    by_length = reporter.current_report()                    # sweep_parameter pole_length: Pendulum's l
    assert [(row.pole_length, row.summary.n) for row in by_length.rows] == [(1.0, 3)]
    reporter.set_parameter("m")                              # every episode so far counts by m
    report = reporter.current_report()
    assert (report.parameter, report.unit) == ("m", "kg")
    assert [(row.value, row.summary.n) for row in report.rows] == [(0.8, 2), (1.2, 1)]
    reporter.episode(pendulum_summary(1.2, 3), EpisodeKey(RUN, 0, 3))
    assert [row.summary.n for row in reporter.current_report().rows] == [2, 2]
    [msg] = [reporter.publish() and reporter.published[-1]]
    assert (msg.parameter_name, msg.parameter_unit) == ("m", "kg")
    assert [row.parameter_value for row in msg.rows] == [0.8, 1.2]
    assert all(row.pole_length != row.pole_length for row in msg.rows)   # NaN: not a length sweep


def test_episodes_without_the_parameter_are_left_out_and_said_once(reporter):
    mujoco = dict(summary(pole_length=float("nan")), parameter_names=["pole_mass"], parameter_values=[5.0])
    for n in range(3):
        assert reporter.episode(dict(mujoco, episode=n), EpisodeKey(RUN, 0, n)) is not None   # the sweep sees them
    report = reporter.current_report()
    assert report.rows == () and report.info["eval_episodes_not_in_report"] == 3
    said = [t for lv, t in reporter.log.lines if "without pole_length" in t]
    assert len(said) == 1 and "pole_mass" in said[0] and "sweep_parameter" in said[0]
    assert "warning" not in {lv for lv, _ in reporter.log.lines}
    reporter.set_parameter("pole_mass")
    assert [(row.value, row.summary.n) for row in reporter.current_report().rows] == [(5.0, 3)]


def test_a_parameter_sweep_report_labels_the_parameter_with_its_unit(tmp_path):
    from rsrl_eval_node import report as reports

    report = reports.build_report({2.5: [1.0, 3.0], 5.0: [2.0]}, (0.1,), parameter="pole_mass", unit="kg")
    md = reports.to_markdown(report)
    assert md.startswith("Evaluation returns by pole_mass [kg]: 3 episodes")
    assert "| pole_mass [kg] |" in md
    assert reports.to_csv(report).splitlines()[0].split(",")[2] == "pole_mass [kg]"
    data = json.loads(reports.to_json(report))                # strict JSON: no NaN pole_length
    assert (data["parameter_name"], data["parameter_unit"]) == ("pole_mass", "kg")
    assert [r["parameter_value"] for r in data["rows"]] == [2.5, 5.0]
    assert all("pole_length" not in r for r in data["rows"])
    lengths = reports.build_report({0.5: [1.0]}, (0.1,))      # a pole-length report: as always
    assert "parameter_name" not in reports.to_json(lengths) and "| pole length |" in reports.to_markdown(lengths)
