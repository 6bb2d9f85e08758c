"""Faults: processes of the graph killed or restarted mid-episode, and a kill mid-checkpoint-write.

env (lockstep, 40-step cap) + agent (R-REINFORCE, training, checkpoints) + eval (recording) run
as separate processes under their own namespace per test:
- SIGKILL the agent mid-episode: the env keeps serving and resends the held step; a restarted
  agent with the same checkpoint_dir resumes from its newest checkpoint; in the bag every
  EpisodeSummary is a complete episode whose steps are all there, each (env_id, episode) is
  summarised at most once and the episode in progress at the kill has no summary;
- SIGKILL the evaluator while the loop runs at full speed (test_eval_node.py covers a paused
  scripted agent): the cut bag opens with read_bag and holds every episode that had finished
  before the kill, each complete; env and agent never notice; a restarted evaluator writes a
  new file and leaves the old one alone;
- restart the env node (Ctrl-C once, SIGKILL once): the agent abandons the partial episode
  (counted as 'restart') and training goes on with increasing training_episodes; the bag shows
  the reused episode keys as a problem (episode ids start again at 0 -- see the docstring of
  test_env_restart...);
- kill mid-checkpoint-write: a child process saving a ~5 MB agent state in a loop is SIGKILLed
  at random moments many times; after each kill latest_checkpoint() picks a file that load()s.
Runtime: about 1 min on 2 idle cores.
No test here reruns on failure: the file passed 20 runs in a row (no reruns) beside two busy-loop
processes, one per core. What made it flaky under load were the test's own timing assumptions,
each now replaced by a wait for what it needs or by a check that holds at any timing:
- discovery matches a new process's publishers to each subscriber one by one, seconds late on a
  starved machine: the evaluator may miss an agent's first summaries, a restarted env's first
  episodes (the test waits until the evaluator records each env run), or its Action topic while
  recording steps; the checks start at the first whole episode recorded and require that nothing
  is lost from there on;
- the test kills a process when its callback sees a step 2, which may lag the loop by a whole
  episode: a kill that lands on a step 0 or a terminal step is not counted and the test kills
  again; a killed agent may have published a summary and not yet logged it.
"""
from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import pytest
from ros_support import spinning_node, start_node, wait_for

pytestmark = pytest.mark.ros

ENV = dict(env="CartPole", max_episode_steps=40, seed=0, resend_period=0.2)
AGENT = dict(algorithm="r_reinforce", beta=-0.1, lr_actor=0.01, seed=0, checkpoint_every=4, log_every=1000)


def ros_params(**params) -> list[str]:
    return [a for k, v in params.items()
            for a in ("-p", f"{k}:={('true' if v else 'false') if isinstance(v, bool) else v}")]


def start(kind, tmp_path, ns, name, **params):
    pkg, exe = {"env": ("rsrl_env_node", "env_node"), "agent": ("rsrl_agent_node", "agent_node"),
                "eval": ("rsrl_eval_node", "eval_node")}[kind]
    return start_node(pkg, exe, tmp_path, name=name, ros_args=ros_params(**params) + ["-r", f"__ns:={ns}"])


class Watch:
    """The test's view of the loop: every EnvStep and EpisodeSummary of one namespace; can
    SIGKILL a process right after an entry at `kill_at_step` of an episode is seen."""

    def __init__(self, node, ns):
        from rsrl_common.topics import ENV_STEP, EPISODE_SUMMARY, STREAM_QOS
        from rsrl_msgs.msg import EnvStep, EpisodeSummary
        self.lock = threading.Lock()
        self.steps = []            # (episode, step, done) in arrival order
        self.changes = 0           # entries that differ from the one before (resends do not)
        self.summaries = []
        self.victim = None
        self.kill_at_step = 2
        node.create_subscription(EnvStep, f"{ns}/{ENV_STEP}", self._on_step, STREAM_QOS)
        node.create_subscription(EpisodeSummary, f"{ns}/{EPISODE_SUMMARY}", self._on_summary, STREAM_QOS)

    def _on_step(self, msg):
        key = (int(msg.episode[0]), int(msg.step[0]), bool(msg.terminated[0] or msg.truncated[0]))
        with self.lock:
            if not self.steps or self.steps[-1] != key:
                self.changes += 1
            self.steps.append(key)
            victim = self.victim
            if victim is not None and key[1] == self.kill_at_step and not key[2]:
                self.victim = None
                os.killpg(victim[0].popen.pid, victim[1])

    def _on_summary(self, msg):
        with self.lock:
            self.summaries.append(msg)

    def kill_mid_episode(self, process, sig=signal.SIGKILL):
        """Send sig right after a step 2 is seen; returns the exit code once it has stopped."""
        with self.lock:
            self.victim = (process, sig)
        wait_for(lambda: process.popen.poll() is not None, 30, "the kill mid-episode")
        code = process.popen.returncode
        process.kill()   # reap, close the log
        self.settle()    # what was already on the way arrives
        return code

    def settle(self, quiet=0.5, timeout=5.0):
        """Wait until no new step (resends aside) has arrived for `quiet` seconds: a starved
        machine delivers what was on the way late."""
        end = time.monotonic() + timeout
        with self.lock:
            n = self.changes
        while time.monotonic() < end:
            time.sleep(quiet)
            with self.lock:
                if self.changes == n:
                    return
                n = self.changes

    def n_summaries(self):
        with self.lock:
            return len(self.summaries)

    def summary_list(self):
        with self.lock:
            return list(self.summaries)

    def held(self):
        """The env's current step once the loop stands still: it is resent every 0.2 s, so the
        newest entries seen are the same one, again and again."""
        def stable():
            with self.lock:
                tail = self.steps[-4:]
            return len(tail) == 4 and len(set(tail)) == 1 and tail[0]
        held = wait_for(stable, 10, "the env to resend its held step")
        with self.lock:
            resends = next(i for i, s in enumerate(reversed(self.steps)) if s != held) - 1 \
                if any(s != held for s in self.steps) else len(self.steps) - 1
        return held, resends


def bag_summaries(path, cut=False):
    """(env_id, episode) of every EpisodeSummary message in the bag, in file order (duplicates
    kept); cut: the file was cut by a kill, read up to its last complete record."""
    return _bag_summaries(path, tolerant=cut)   # at a cut: mcap's EndOfFile / struct.error


def _bag_summaries(path, tolerant=False):
    from mcap.records import Channel, Message
    from mcap.stream_reader import StreamReader
    from mcap_ros2.decoder import DecoderFactory
    keys, channels, decoders = [], {}, {}
    factory = DecoderFactory()
    schemas = {}
    with open(path, "rb") as f:
        records = StreamReader(f).records
        while True:
            try:
                record = next(records)
            except StopIteration:
                break
            except Exception:
                if tolerant:
                    break
                raise
            if type(record).__name__ == "Schema":
                schemas[record.id] = record
            elif isinstance(record, Channel):
                channels[record.id] = record
            elif isinstance(record, Message):
                channel = channels[record.channel_id]
                schema = schemas[channel.schema_id]
                if schema.name != "rsrl_msgs/msg/EpisodeSummary":
                    continue
                decode = decoders.setdefault(schema.id, factory.decoder_for(channel.message_encoding, schema))
                msg = decode(record.data)
                keys.append((int(msg.run_id), int(msg.env_id), int(msg.episode)))
    return keys


def check_summaries_are_whole_episodes(contents, summary_keys, actions_may_lag=()):
    """actions_may_lag: episodes some of whose actions may be missing (a kill right after the
    episode was flushed: the Action topic is a separate queue that can lag the EnvStep one; or
    an evaluator whose Action subscription discovery matched later than its EnvStep one)."""
    for key in summary_keys:
        ep = contents.episodes[key]
        s = ep.summary
        assert ep.finished, (key, ep.steps)
        assert ep.steps == list(range(s["length"] + 1)), (key, ep.steps)   # every step, once, in order
        assert ep.episode_return == pytest.approx(s["episode_return"], abs=1e-12)
        assert ep.terminated == s["terminated"]
        if key in actions_may_lag:   # a contiguous run of them, once each
            a0 = ep.action_steps[0] if ep.action_steps else 0
            assert ep.action_steps == list(range(a0, a0 + len(ep.action_steps))), (key, ep.action_steps)
        else:
            assert ep.action_steps == list(range(s["length"] + 1)), (key, ep.action_steps)


def logged_episodes(output):
    """[(training_episodes, return)] from an agent's log (log_every 1)."""
    return [(int(n), float(r)) for n, r in re.findall(r"train episode (\d+): return ([-\d.e+]+),", output)]


# This test was xfail for a while: two clean-clone runs found 13 summaries in the bag that no agent
# of the test had logged. The cause was another test session in the same fixed ROS_DOMAIN_ID (44)
# whose /fault_agent graph published into ours; sessions now claim a free domain each
# (rsrl_common.dds_domain) and the same failure, reproduced with two sessions forced into one
# domain, is gone with claimed domains.
def test_agent_sigkill_mid_episode_resumes_and_the_bag_has_no_half_episode(tmp_path):
    from rsrl_agent_node.algorithms import latest_checkpoint, load
    from rsrl_eval_node.bag_reader import read_bag
    ns, ckpt, bags = "/fault_agent", tmp_path / "ckpt", tmp_path / "bags"
    agent_params = dict(AGENT, checkpoint_dir=str(ckpt), log_every=1)
    procs = []
    try:
        with spinning_node("fault_agent_watch") as node:
            watch = Watch(node, ns)
            ev = start("eval", tmp_path, ns, "eval", bag_dir=str(bags), report_period=0.5)
            env = start("env", tmp_path, ns, "env", **ENV)
            procs += [ev, env]
            wait_for(lambda: "recording to" in ev.output, 30, "the evaluator", process=ev)
            # The kill is sent when the test sees a step 2, but on a starved machine the test's
            # callback can lag the loop by a whole episode: the kill then lands on a step 0 or a
            # terminal step (no half episode to abandon). Such kills are not counted; the test
            # kills again until three have landed mid-episode.
            held_episodes, between_episodes, agent_starts = [], 0, []
            for attempt in range(8):
                agent = start("agent", tmp_path, ns, f"agent{attempt}", **agent_params)
                procs.append(agent)
                before = watch.n_summaries()
                agent_starts.append(before)   # the summaries the test sees from here on are this agent's
                wait_for(lambda: watch.n_summaries() >= before + 9, 90, "9 training episodes", process=agent)
                watch.kill_mid_episode(agent)
                (episode, step, done), resends = watch.held()
                assert env.alive() and resends >= 2   # the env keeps serving: it resends the held step
                saved = int(load(latest_checkpoint(ckpt)).episodes_completed[0])
                assert saved % 4 == 0 and saved >= 8
                if 0 < step and not done:
                    held_episodes.append(episode)
                else:
                    between_episodes += 1
                if len(held_episodes) == 3:
                    break
            assert len(held_episodes) == 3, f"only {len(held_episodes)} of {attempt + 1} kills landed mid-episode"
            last = start("agent", tmp_path, ns, "agent_last", **agent_params)
            procs.append(last)
            before = watch.n_summaries()
            agent_starts.append(before)
            wait_for(lambda: watch.n_summaries() >= before + 3, 60, "training after the last restart", process=last)
            summaries = watch.summary_list()
            assert last.interrupt() == 0
            assert ev.interrupt() == 0, ev.output[-3000:]
            env.interrupt()
    finally:
        for p in procs:
            p.kill()

    # each restarted agent resumed from the newest checkpoint at its start (its own log: the
    # test's and the evaluator's subscriptions may miss an agent's first summaries to discovery)
    outputs = [p.output for p in procs if p.args[0].endswith("agent_node")]
    for output in outputs[1:]:
        path = re.search(r"resumed from (\S+);", output).group(1)
        resumed_from = int(re.search(r"agent_(\d+)\.pt", path).group(1))
        assert logged_episodes(output)[0][0] == resumed_from + 1, (path, logged_episodes(output)[:3])
    # the held episode of each kill: answered by the next agent, never summarised
    summarised = [(s.env_id, s.episode) for s in summaries]
    for episode in held_episodes:
        assert (0, episode) not in summarised
    assert "'unsynchronised'" in re.search(r"shutting down: .*", last.output).group(0)

    [bag] = sorted(bags.glob("*.mcap"))
    contents = read_bag(bag)
    assert not contents.truncated and not contents.problems, contents.problems
    keys = bag_summaries(bag)
    assert len(keys) == len(set(keys)), "an episode summarised twice"
    # every summary in the bag is one an agent logged (none from another graph). A killed agent
    # publishes an episode's summary, then logs it: a kill between the two (the test's kill can
    # land anywhere when its callback lags the loop) leaves one summary its log lacks.
    in_bag = {(contents.episodes[k].summary["training_episodes"], contents.episodes[k].summary["episode_return"])
              for k in keys}
    logged = [logged_episodes(o) for o in outputs]
    cut_short = {log[-1][0] + 1 for log in logged[:-1] if log}
    unlogged = in_bag - {e for log in logged for e in log}
    assert {n for n, _ in unlogged} <= cut_short and len(unlogged) <= len(cut_short), (unlogged, cut_short)
    # Nothing is lost once the evaluator has matched an agent: discovery matches each new agent's
    # publishers some time after it starts (episodes late under load; an agent killed after 9
    # episodes may be gone before), but from the first of its summaries in the bag on, every one
    # the test saw from it is there (a killed agent's last may not have left the process).
    bag_keys = set(keys)
    bounds = agent_starts + [len(summaries)]
    recorded = 0
    for i in range(len(agent_starts)):
        seen = [(s.run_id, s.env_id, s.episode) for s in summaries[bounds[i]:bounds[i + 1]]]
        first = next((j for j, k in enumerate(seen) if k in bag_keys), len(seen))
        whole = seen[first:] if i == len(agent_starts) - 1 else seen[first:-1]
        assert set(whole) <= bag_keys, (i, first, [k for k in whole if k not in bag_keys])
        recorded += len(seen) - first
    assert recorded >= 5, agent_starts
    # each agent's summaries are one run of training_episodes n, n + 1, ... in the bag; the
    # evaluator's Action subscription is matched separately from its summary one, so the first
    # episodes of a run may lack actions -- until the first with all of them, from then on none.
    # A new agent's run starts where the count does not go on by one, or where the test saw the
    # summary come from the next agent: an agent killed just after a checkpoint is resumed from
    # its own last count, so the next agent's count goes on by one.
    agent_of = {}
    for i in range(len(agent_starts)):
        for s in summaries[bounds[i]:bounds[i + 1]]:
            agent_of[(s.run_id, s.env_id, s.episode)] = i
    window, previous, previous_agent, lagging = set(), None, None, True
    for k in sorted(keys, key=lambda k: k[2]):
        ep = contents.episodes[k]
        n = ep.summary["training_episodes"]
        agent_index = agent_of.get(k, previous_agent)   # a summary the test missed: the same agent
        if previous is None or n != previous + 1 or agent_index != previous_agent:
            lagging = True   # a new agent's run
        previous, previous_agent = n, agent_index
        if lagging:
            window.add(k)
            lagging = ep.action_steps != list(range(ep.summary["length"] + 1))
    check_summaries_are_whole_episodes(contents, keys, actions_may_lag=window)
    for episode in held_episodes:   # played to its end under the next agent, not summarised
        [ep] = contents.episodes_of(0, episode)   # one env run: the key is in the bag once
        assert ep.summary is None and ep.finished and ep.steps == list(range(len(ep.steps)))


def test_evaluator_sigkill_while_the_loop_runs(tmp_path):
    from rsrl_eval_node.bag_reader import read_bag
    ns, bags = "/fault_eval", tmp_path / "bags"
    procs = []
    try:
        with spinning_node("fault_eval_watch") as node:
            watch = Watch(node, ns)
            ev = start("eval", tmp_path, ns, "eval", bag_dir=str(bags), report_period=0.5)
            wait_for(lambda: "recording to" in ev.output, 30, "the evaluator", process=ev)
            env = start("env", tmp_path, ns, "env", **ENV)
            agent = start("agent", tmp_path, ns, "agent", **AGENT)
            procs += [ev, env, agent]
            wait_for(lambda: watch.n_summaries() >= 8, 90, "8 episodes", process=agent)
            [first] = sorted(bags.glob("*.mcap"))

            def on_disk():
                c = read_bag(first)
                return {k for k, ep in c.episodes.items() if ep.finished and ep.summary is not None
                        and ep.steps[:1] == [0] and ep.action_steps[:1] == [0]}
            # discovery matches the evaluator's three subscriptions one by one, seconds after the
            # loop started on a busy machine: the bag starts with the first episode seen whole
            # (steps, actions and summary)
            start_episode = min(wait_for(on_disk, 30, "a whole episode on disk", process=ev))[2]
            recorded = lambda: {(s.run_id, s.env_id, s.episode) for s in watch.summary_list()
                                if s.episode >= start_episode}
            finished = wait_for(lambda: len(recorded()) >= 5 and recorded(), 60, "5 recorded episodes", process=ev)
            wait_for(lambda: on_disk() >= finished, 30, "the evaluator to flush those episodes", process=ev)
            ev.kill()                                    # the loop is running: mid-episode
            size = first.stat().st_size
            n = watch.n_summaries()
            wait_for(lambda: watch.n_summaries() >= n + 3, 60, "the loop to go on without the evaluator",
                     process=agent)
            ev2 = start("eval", tmp_path, ns, "eval2", bag_dir=str(bags), report_period=0.5)
            procs.append(ev2)
            wait_for(lambda: "first EnvStep recorded" in ev2.output, 30, "the new evaluator", process=ev2)
            second = wait_for(lambda: [p for p in sorted(bags.glob("*.mcap")) if p != first], 10, "the new bag")[0]

            def whole_in_second():
                c = read_bag(second)
                return [k for k, ep in c.episodes.items() if ep.summary is not None
                        and ep.steps[:1] == [0] and ep.action_steps[:1] == [0]]
            # discovery matches the new evaluator's three subscriptions one by one (seconds apart
            # on a busy machine): wait until it records whole episodes, summaries and actions too
            wait_for(lambda: len(whole_in_second()) >= 3, 60, "whole episodes in the new bag", process=ev2)
            agent.interrupt()
            assert ev2.interrupt() == 0, ev2.output[-3000:]
            env.interrupt()
            summaries = watch.summary_list()
    finally:
        for p in procs:
            p.kill()

    contents = read_bag(first)
    assert contents.truncated and first.stat().st_size == size   # cut by the kill, never touched again
    all_with_summary = [k for k, ep in contents.episodes.items() if ep.summary is not None]
    # summaries and steps of episodes before start_episode may be in the bag without the rest
    # (their subscriptions matched later); from start_episode on every episode is whole
    with_summary = [k for k in all_with_summary if k[2] >= start_episode]
    assert set(with_summary) >= finished
    # the episodes finished (and on disk) before the kill are whole, actions too; those that
    # finished in the last moments are whole too, but their trailing actions may be cut off
    check_summaries_are_whole_episodes(contents, with_summary, actions_may_lag=set(with_summary) - finished)
    keys = bag_summaries(first, cut=True)
    assert len(keys) == len(set(keys)) and set(keys) == set(all_with_summary)
    # the new evaluator's bag, and on a slow machine the parts it split into (max_bag_episodes)
    others = [p for p in sorted(bags.glob("*.mcap")) if p != first]
    assert second in others and all(p == second or p.name.startswith(second.stem + ".part-") for p in others), others
    later = read_bag(second)
    assert not later.truncated
    assert set(later.episodes).isdisjoint(finished)
    by_key = {(s.run_id, s.env_id, s.episode): s for s in summaries}
    whole = [k for k, ep in later.episodes.items() if ep.summary is not None and ep.steps[:1] == [0]]
    assert len(whole) >= 2
    # the new evaluator's three subscriptions are matched by discovery one by one: the actions of
    # its first episodes may be missing; from the first episode recorded with its actions on, all
    first_with_actions = min(k for k in whole if later.episodes[k].action_steps[:1] == [0])
    check_summaries_are_whole_episodes(later, whole,
                                       actions_may_lag={k for k in whole if k < first_with_actions})
    for k in whole:
        assert later.episodes[k].summary["episode_return"] == by_key[k].episode_return
    # only what came before the new evaluator had joined lacks its start (the episode in
    # progress, summaries of episodes that ran without an evaluator); from then on all is whole
    partial = sorted(k for k, ep in later.episodes.items() if ep.steps[:1] != [0])
    assert all(k < min(whole) for k in partial), (partial, whole)


def test_env_restart_resynchronises_the_agent(tmp_path):
    """Episode ids start again at 0 when the env node restarts; each start is a new run id, so a
    bag recorded across the restarts keeps the three runs' episodes apart."""
    from rsrl_eval_node.bag_reader import read_bag
    ns, bags = "/fault_env", tmp_path / "bags"
    procs = []
    try:
        with spinning_node("fault_env_watch") as node:
            watch = Watch(node, ns)
            ev = start("eval", tmp_path, ns, "eval", bag_dir=str(bags), report_period=0.5)
            wait_for(lambda: "recording to" in ev.output, 30, "the evaluator", process=ev)
            agent = start("agent", tmp_path, ns, "agent", **AGENT)
            procs += [ev, agent]
            env = start("env", tmp_path, ns, "env0", **ENV)
            procs.append(env)
            wait_for(lambda: watch.n_summaries() >= 5, 90, "5 episodes", process=agent)

            def evaluator_records(env):
                """Wait until the evaluator records env's run (discovery may match it late)."""
                run = wait_for(lambda: re.search(r"run id ([0-9a-f]{16});", env.output), 30, "the env's run id",
                               process=env).group(1)
                wait_for(lambda: f"recording run {run} " in ev.output, 90, f"the evaluator to record run {run}",
                         process=ev)
            evaluator_records(env)
            # Each way of stopping the env must land inside an episode once. The kill is sent when
            # the test sees a step 2, but on a starved machine the test's callback can lag the loop
            # by an episode: a kill right after a terminal step leaves no partial episode (the
            # agent then counts an 'episode_jump', not a 'restart'), and is tried again.
            starts, between_episodes = 1, 0
            for how in ("sigint", "sigkill"):
                for _ in range(4):
                    code = watch.kill_mid_episode(env, signal.SIGINT if how == "sigint" else signal.SIGKILL)
                    assert code == (0 if how == "sigint" else -signal.SIGKILL), env.output[-2000:]
                    with watch.lock:
                        last = watch.steps[-1]
                    trained = watch.summary_list()[-1].training_episodes
                    time.sleep(0.5)
                    assert agent.alive()
                    env = start("env", tmp_path, ns, f"env{starts}", **ENV)
                    starts += 1
                    procs.append(env)
                    n = watch.n_summaries()
                    wait_for(lambda: watch.n_summaries() >= n + 3, 60, f"training after the {how} restart",
                             process=agent)
                    evaluator_records(env)
                    new = watch.summary_list()[n:]
                    assert [s.episode for s in new[:3]] == [0, 1, 2]              # the new env's episodes
                    assert [s.training_episodes for s in new[:3]] == [trained + 1, trained + 2, trained + 3]
                    if not last[2]:     # stopped inside an episode (its step 0 answered at least)
                        break
                    between_episodes += 1
                assert not last[2], f"no {how} landed inside an episode in 4 tries"
            assert agent.interrupt() == 0
            env.interrupt()
            assert ev.interrupt() == 0
    finally:
        for p in procs:
            p.kill()
    shutdown = re.search(r"shutting down: .*", agent.output).group(0)
    unexpected, abandoned = shutdown.split("abandoned episodes: ")
    assert "'restart': 2" in unexpected and "'restart': 2" in abandoned, shutdown
    assert between_episodes == 0 or f"'episode_jump': {between_episodes}" in unexpected, shutdown
    [bag] = sorted(bags.glob("*.mcap"))
    contents = read_bag(bag)
    assert not contents.problems, contents.problems   # no episode key seen again
    run_ids = [int(r["run_id"]) for r in contents.runs]
    assert len(run_ids) == starts and len(set(run_ids)) == starts and 0 not in run_ids, contents.runs
    assert contents.run_ids == run_ids                # the bag's episodes come from those runs
    # each run's episodes count from 0 again (seen by the test above); in the bag each run's
    # episodes are keyed under its own run id, a contiguous range from where the evaluator joined
    # it (discovery may match a restarted env some episodes late)
    for run_id in run_ids:
        episodes = sorted(e for (run, _, e) in contents.episodes if run == run_id)
        assert episodes == list(range(episodes[0], episodes[-1] + 1)), (run_id, episodes)
    summaries = [ep.summary for ep in contents.episodes.values() if ep.summary is not None]
    assert all(s["run_id"] == key[0] for key, s in
               ((k, ep.summary) for k, ep in contents.episodes.items() if ep.summary is not None))
    assert len(summaries) == len({(s["run_id"], s["env_id"], s["episode"]) for s in summaries})


SAVER = textwrap.dedent("""
    import json, os, random, signal, sys, time
    import torch
    torch.set_num_threads(1)
    from rsrl_agent_node.algorithms import latest_checkpoint, load, make_agents, save, CheckpointError
    directory, rounds = sys.argv[1], int(sys.argv[2])
    # big enough that one save takes a while: ~5 MB of weights + Adam state
    agents = make_agents("r_ac", 4, 2, 512, beta=-0.1, seed=0, num_agents=128)
    rng = random.Random(0)
    report = {"rounds": 0, "loaded": 0, "tmp_left": 0, "files": [], "save_s": None}
    t = time.perf_counter(); save(agents, os.path.join(directory, "agent_000000000.pt"))
    report["save_s"] = time.perf_counter() - t
    for r in range(rounds):
        pid = os.fork()
        if pid == 0:   # the writer: saves and prunes like the agent node, until killed
            i = 1 + r * 100000
            while True:
                save(agents, os.path.join(directory, f"agent_{i:09d}.pt"))
                for old in sorted(f for f in os.listdir(directory) if f.endswith(".pt") and not f.startswith("."))[:-2]:
                    os.unlink(os.path.join(directory, old))
                i += 1
        time.sleep(rng.uniform(0.0, 4 * report["save_s"]))
        os.kill(pid, signal.SIGKILL)
        os.waitpid(pid, 0)
        path = latest_checkpoint(directory)
        loaded = load(path)          # raises CheckpointError on a partial file
        assert loaded.state_dict()["hyper"] == agents.state_dict()["hyper"]
        report["rounds"] += 1
        report["loaded"] += 1
        report["tmp_left"] = sum(1 for f in os.listdir(directory) if f.endswith(".tmp"))
        report["files"].append(os.path.basename(path))
    print(json.dumps(report))
""")


def test_kill_mid_checkpoint_write_never_leaves_an_unloadable_latest(tmp_path):
    script = tmp_path / "saver.py"
    script.write_text(SAVER)
    directory = tmp_path / "ckpt"
    directory.mkdir()
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(Path(__file__).resolve().parents[1] / "src" / "rsrl_agent_node"), os.environ.get("PYTHONPATH", "")]))
    result = subprocess.run([sys.executable, str(script), str(directory), "40"], capture_output=True,
                            text=True, timeout=240, env=env)
    assert result.returncode == 0, result.stderr[-3000:]
    report = json.loads(result.stdout.strip().splitlines()[-1])
    assert report["rounds"] == report["loaded"] == 40
    # kills landed mid-write: interrupted saves left their temporary files (ignored by latest_checkpoint)
    assert report["tmp_left"] > 0, report
    assert len({f for f in report["files"]}) > 10, report   # the latest moved on between kills
