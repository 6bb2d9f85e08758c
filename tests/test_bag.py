"""MCAP recording: round trip through mcap's own reader, metadata, durability under SIGKILL."""
import math
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import yaml
from mcap.reader import NonSeekingReader, make_reader
from mcap_ros2.decoder import DecoderFactory

from rsrl_eval_node import ros2_schemas
from rsrl_eval_node.bag_reader import (
    NotMcapError,
    NotRsrlBagError,
    TruncatedBagError,
    read_bag,
    recover_bag,
)
from rsrl_eval_node.bag_writer import BagExistsError, BagWriter, fresh_bag_path

REPO = Path(__file__).resolve().parents[1]
EVAL_SRC = REPO / "src" / "rsrl_eval_node"


# ----------------------------------------------------------------------------- synthetic run
def env_step(ep, t, length, pole=0.5, kind="CartPole"):
    """EnvStep dict of a 1-env CartPole episode of `length` actions; reward 1 per action."""
    obs = np.array([0.01 * t, 0.1, 0.02 * t, -0.1]) + ep  # numpy on purpose
    return {
        "header": {"stamp": {"sec": 100 + ep, "nanosec": t}, "frame_id": kind},
        "env_id": [0], "episode": [ep], "step": [t], "observation_size": 4,
        "observation": obs, "reward": [0.0 if t == 0 else 1.0],
        "terminated": [t == length and length < 200], "truncated": [t == length and length == 200],
        "pole_length": [pole],
    }


def action(ep, t):
    return {"header": {"stamp": {"sec": 100 + ep, "nanosec": t}}, "env_id": [0],
            "episode": [ep], "step": [t], "action": [t % 2]}


def summary(ep, length, pole=0.5):
    return {"header": {"stamp": {"sec": 100 + ep, "nanosec": 999}}, "env_id": 0, "episode": ep,
            "mode": "eval", "episode_return": float(length), "discounted_return": 1.0,
            "length": length, "terminated": length < 200, "pole_length": pole,
            "algorithm": "r_reinforce", "beta": -0.1, "training_episodes": 2000}


def write_episode(w, ep, length, pole=0.5, clock=None):
    for t in range(length + 1):
        now = None if clock is None else next(clock)
        w.write_env_step(env_step(ep, t, length, pole), log_time_ns=now)
        if t < length:
            w.write_action(action(ep, t), log_time_ns=now)
    w.write_episode_summary(summary(ep, length, pole))


LENGTHS = [3, 7, 200, 5]  # 200 = truncated at the cap
POLES = [0.5, 0.5, 1.0, 1.0]


@pytest.fixture
def run_bag(tmp_path):
    path = tmp_path / "run.mcap"
    clock = iter(range(1_000_000_000, 2_000_000_000, 1000))
    with BagWriter(path, metadata={"algorithm": "r_reinforce"}) as w:
        for ep, (n, pole) in enumerate(zip(LENGTHS, POLES)):
            write_episode(w, ep, n, pole, clock)
        w.write_risk_report({"algorithm": "r_reinforce", "beta": -0.1, "alphas": [0.1, 0.9],
                             "rows": [{"pole_length": 0.5, "num_episodes": 2, "mean": 5.0,
                                       "std": 2.8, "value_at_risk": [3.0, 7.0],
                                       "cvar": [3.0, 5.0], "cvar_conditional_mean": [3.0, 5.0]}]})
    return path


def decoded(path, reader_cls=None):
    with open(path, "rb") as f:
        if reader_cls is None:
            reader = make_reader(f, decoder_factories=[DecoderFactory()])
            return [(s.name, c.topic, m, d) for s, c, m, d in reader.iter_decoded_messages()]
        reader = reader_cls(f, decoder_factories=[DecoderFactory()])
        out = []
        try:
            for s, c, m, d in reader.iter_decoded_messages(log_time_order=False):
                out.append((s.name, c.topic, m, d))
        except Exception:  # truncated tail
            pass
        return out


# ----------------------------------------------------------------------------- round trip
def test_mcap_own_reader_roundtrip(run_bag):
    msgs = decoded(run_bag)
    steps = [(d.episode[0], d.step[0], d.reward[0]) for n, _, _, d in msgs
             if n == "rsrl_msgs/msg/EnvStep"]
    expected = [(ep, t, 0.0 if t == 0 else 1.0) for ep, n in enumerate(LENGTHS)
                for t in range(n + 1)]
    assert steps == expected
    returns = {}
    for ep, _t, r in steps:
        returns[ep] = returns.get(ep, 0.0) + r
    assert returns == {0: 3.0, 1: 7.0, 2: 200.0, 3: 5.0}
    summaries = [d for n, _, _, d in msgs if n == "rsrl_msgs/msg/EpisodeSummary"]
    assert [(s.episode, s.episode_return, s.mode, s.pole_length) for s in summaries] == [
        (0, 3.0, "eval", 0.5), (1, 7.0, "eval", 0.5), (2, 200.0, "eval", 1.0), (3, 5.0, "eval", 1.0)]
    actions = [d for n, _, _, d in msgs if n == "rsrl_msgs/msg/Action"]
    assert len(actions) == sum(LENGTHS)
    reports = [d for n, _, _, d in msgs if n == "rsrl_msgs/msg/RiskReport"]
    assert reports[0].rows[0].cvar == [3.0, 5.0] and reports[0].alphas == [0.1, 0.9]
    # log time as given (ns), publish time from header.stamp
    first = next(m for n, _, m, _ in msgs if n == "rsrl_msgs/msg/EnvStep")
    assert first.log_time == 1_000_000_000 and first.publish_time == 100 * 10**9


def test_schema_names_and_qos_metadata(run_bag):
    with open(run_bag, "rb") as f:
        reader = make_reader(f)
        header = reader.get_header()
        summary_ = reader.get_summary()
    assert header.profile == "ros2"
    by_topic = {c.topic: c for c in summary_.channels.values()}
    names = {t: summary_.schemas[c.schema_id].name for t, c in by_topic.items()}
    assert names == {
        "/env_step": "rsrl_msgs/msg/EnvStep", "/action": "rsrl_msgs/msg/Action",
        "/episode_summary": "rsrl_msgs/msg/EpisodeSummary",
        "/risk_report": "rsrl_msgs/msg/RiskReport",
        "/env_state/env_0": "sensor_msgs/msg/JointState",
    }
    for c in by_topic.values():
        assert c.message_encoding == "cdr"
        assert summary_.schemas[c.schema_id].encoding == "ros2msg"
        qos = yaml.safe_load(c.metadata["offered_qos_profiles"])
        assert isinstance(qos, list) and qos[0]["reliability"] == "reliable"
        assert qos[0]["durability"] == "volatile" and qos[0]["history"] == "keep_last"
        assert qos[0]["depth"] == 10 and qos[0]["deadline"] == {"sec": 9223372036,
                                                                 "nsec": 854775807}
    # rosbag2-style dependency sections in the schema text
    text = summary_.schemas[by_topic["/risk_report"].schema_id].data.decode()
    assert "\n" + "=" * 80 + "\nMSG: rsrl_msgs/RiskRow\n" in text
    assert "\nMSG: std_msgs/Header\n" in text and "\nMSG: builtin_interfaces/Time\n" in text


def test_joint_state_decodes(run_bag):
    js = [(t, d) for n, t, _, d in decoded(run_bag) if n == "sensor_msgs/msg/JointState"]
    assert len(js) == sum(n + 1 for n in LENGTHS)
    topic, d = js[1]  # episode 0, step 1: obs = [0.01, 0.1, 0.02, -0.1]
    assert topic == "/env_state/env_0"
    assert d.name == ["cart", "pole"]
    assert d.position == pytest.approx([0.01, 0.02]) and d.velocity == pytest.approx([0.1, -0.1])
    assert d.header.stamp.sec == 100 and d.header.stamp.nanosec == 1
    # effort: the force that drove the cart into this state (the action of the step before)
    efforts = [list(d.effort) for _, d in js]
    assert efforts[0] == [0.0, 0.0]                       # step 0: nothing applied yet
    assert efforts[1] == [-10.0, 0.0] and efforts[2] == [10.0, 0.0]   # actions 0 then 1 (t % 2)
    assert efforts[LENGTHS[0] + 1] == [0.0, 0.0]          # episode 1 starts unforced


def test_acrobot_joint_state_and_object_messages(tmp_path):
    th1, th2 = 0.3, -2.0
    obs = np.array([math.cos(th1), math.sin(th1), math.cos(th2), math.sin(th2), 0.5, -0.7])
    # an rclpy-like object: attributes, numpy arrays, nested header object
    step = SimpleNamespace(
        header=SimpleNamespace(stamp=SimpleNamespace(sec=5, nanosec=6), frame_id="Acrobot"),
        env_id=np.array([3], dtype=np.uint32), episode=[0], step=[0], observation_size=6,
        observation=obs, reward=np.zeros(1), terminated=[False], truncated=[False],
        pole_length=np.array([1.0]))
    with BagWriter(tmp_path / "a.mcap") as w:
        w.write_env_step(step)
        w.write_action({"env_id": [3], "episode": [0], "step": [0], "action": [2]})
        w.write_action({"env_id": [3], "episode": [0], "step": [0], "action": [0]})  # dropped duplicate
        step.step = [1]
        w.write_env_step(step)
    (t, d), (_, d1) = [(t, d) for n, t, _, d in decoded(tmp_path / "a.mcap")
                       if n == "sensor_msgs/msg/JointState"]
    assert t == "/env_state/env_3" and d.name == ["joint1", "joint2"]
    assert d.position == pytest.approx([th1, th2]) and d.velocity == pytest.approx([0.5, -0.7])
    assert list(d.effort) == [0.0, 0.0] and list(d1.effort) == [0.0, 1.0]  # +1 N m on the elbow


def test_own_reader_episodes(run_bag):
    c = read_bag(run_bag)
    assert not c.truncated and c.truncation_error is None
    assert list(c.episodes) == [(0, 0, 0), (0, 0, 1), (0, 0, 2), (0, 0, 3)]  # no run id: run 0
    for ep, n in enumerate(LENGTHS):
        e = c.episodes[(0, 0, ep)]
        assert e.steps == list(range(n + 1)) and e.episode_return == float(n)
        assert e.actions == [t % 2 for t in range(n)] and e.action_steps == list(range(n))
        assert e.pole_length == POLES[ep] and e.finished and e.summary["episode"] == ep
        assert e.env_kind == "CartPole" and len(e.observations[0]) == 4
    assert c.episodes[(0, 0, 2)].truncated and not c.episodes[(0, 0, 2)].terminated
    assert c.returns_by_pole_length("eval") == {0.5: [3.0, 7.0], 1.0: [200.0, 5.0]}
    assert c.metadata["rsrl"]["algorithm"] == "r_reinforce"
    assert len(c.risk_reports) == 1 and c.risk_reports[0]["rows"][0]["num_episodes"] == 2
    assert c.message_counts["/env_state/env_0"] == sum(n + 1 for n in LENGTHS)


# ----------------------------------------------------------------------------- overwrite
def test_refuses_overwrite(tmp_path, run_bag):
    before = run_bag.read_bytes()
    with pytest.raises(BagExistsError, match="refusing to overwrite"):
        BagWriter(run_bag)
    assert run_bag.read_bytes() == before
    a = BagWriter.create_fresh(tmp_path / "bags")
    b = BagWriter.create_fresh(tmp_path / "bags")
    assert a.path != b.path and a.path.parent == tmp_path / "bags"
    assert a.path.name.startswith("rsrl_") and a.path.suffix == ".mcap"
    a.close()
    b.close()
    p = fresh_bag_path(tmp_path / "bags")
    assert not p.exists()


def test_schema_search_path_installed_layout(tmp_path):
    # a colcon install prefix: <prefix>/share/rsrl_msgs/msg/*.msg
    share = tmp_path / "prefix" / "share" / "rsrl_msgs" / "msg"
    share.mkdir(parents=True)
    for f in (REPO / "msgs" / "msg").glob("*.msg"):
        (share / f.name).write_text(f.read_text())
    venv = Path(sys.prefix)
    text = ros2_schemas.build_schema_text("rsrl_msgs/msg/RiskReport",
                                          [tmp_path / "prefix", venv])
    assert text == ros2_schemas.build_schema_text("rsrl_msgs/msg/RiskReport")
    with pytest.raises(ros2_schemas.SchemaNotFoundError, match="rsrl_msgs/msg/EnvStep"):
        ros2_schemas.build_schema_text("rsrl_msgs/msg/EnvStep", [tmp_path / "nothing"])


# ----------------------------------------------------------------------------- durability
def test_flushed_episodes_visible_while_writing(tmp_path):
    path = tmp_path / "live.mcap"
    w = BagWriter(path)
    write_episode(w, 0, 4)
    for t in range(3):  # half an episode, still in memory
        w.write_env_step(env_step(1, t, 10))
    c = read_bag(path)  # the writer is still open: no footer yet
    assert c.truncated and [k for k, e in c.episodes.items() if e.finished] == [(0, 0, 0)]
    assert c.episodes[(0, 0, 0)].summary is not None
    with pytest.raises(TruncatedBagError) as info:
        read_bag(path, strict=True)
    assert info.value.contents.episodes[(0, 0, 0)].steps == [0, 1, 2, 3, 4]
    w.close()
    assert not read_bag(path).truncated


CHILD = textwrap.dedent(
    """
    import sys, time
    sys.path.insert(0, {src!r})
    sys.path.insert(0, {tests!r})
    from test_bag import BagWriter, write_episode, env_step, action
    w = BagWriter({path!r}, chunk_size={chunk_size})
    for ep, n in enumerate([3, 6, 9]):
        write_episode(w, ep, n)
    for t in range(100):  # half of episode 3 (length 200)
        w.write_env_step(env_step(3, t, 200))
        w.write_action(action(3, t))
    print("READY", flush=True)
    time.sleep(60)
    """
)


# 1 MiB: episode 3 is only in memory when the child dies. 300 B: size-triggered chunks of
# episode 3 overflow the file buffer, so part of it (often with a torn last record) is on disk.
@pytest.mark.parametrize("chunk_size", [1 << 20, 300])
def test_sigkill_mid_episode(tmp_path, chunk_size):
    path = tmp_path / "crash.mcap"
    script = CHILD.format(src=str(EVAL_SRC), tests=str(REPO / "tests"), path=str(path),
                          chunk_size=chunk_size)
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline()
        assert line.strip() == "READY", f"child said {line!r}"
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == -signal.SIGKILL

    c = read_bag(path)
    assert c.truncated and "truncated" in c.truncation_error
    for ep, n in enumerate([3, 6, 9]):
        e = c.episodes[(0, 0, ep)]
        assert e.finished and e.steps == list(range(n + 1)) and e.episode_return == float(n)
        assert e.summary is not None and e.summary["episode_return"] == float(n)
        assert e.actions == [t % 2 for t in range(n)]
    if chunk_size == 300:
        partial = c.episodes[(0, 0, 3)]
        assert not partial.finished and 0 < len(partial.steps) < 100
        assert partial.steps == list(range(len(partial.steps)))
    else:
        assert (0, 0, 3) not in c.episodes
    assert [e.episode for e in c.finished_episodes()] == [0, 1, 2]

    # mcap's own streaming reader gets the same finished episodes out of the cut file
    steps = [(d.episode[0], d.step[0]) for n, _, _, d in decoded(path, NonSeekingReader)
             if n == "rsrl_msgs/msg/EnvStep"]
    for ep, n in enumerate([3, 6, 9]):
        assert [t for e, t in steps if e == ep] == list(range(n + 1))

    # a tail cut inside the last record (torn write) is handled the same way
    data = path.read_bytes()
    for cut in (len(data) - 1, len(data) - 17, len(data) - 100):
        torn = tmp_path / f"torn_{cut}.mcap"
        torn.write_bytes(data[:cut])
        t = read_bag(torn)
        assert t.truncated
        assert len(t.finished_episodes()) >= 2  # at most the last flushed record is lost


    # a finished copy opens in mcap's seeking reader (and Rerun), read_bag sees it complete
    fixed, copied = recover_bag(path)
    assert fixed.name == "crash.recovered.mcap" and copied == c.message_count
    again = read_bag(fixed)
    assert not again.truncated
    assert {k: e.steps for k, e in again.episodes.items()} == {
        k: e.steps for k, e in c.episodes.items()}
    assert len(decoded(fixed)) == copied
    with pytest.raises(FileExistsError):
        recover_bag(path)


# ----------------------------------------------------------------------------- bad files
def test_garbage_and_empty_files(tmp_path):
    g = tmp_path / "garbage.mcap"
    g.write_bytes(b"this is not an mcap file at all\n" * 10)
    with pytest.raises(NotMcapError, match="not an MCAP file"):
        read_bag(g)
    e = tmp_path / "empty.mcap"
    e.write_bytes(b"")
    with pytest.raises(NotMcapError, match="empty"):
        read_bag(e)


def test_foreign_mcap(tmp_path):
    from mcap_ros2.writer import Writer

    path = tmp_path / "foreign.mcap"
    with open(path, "wb") as f:
        w = Writer(f)
        schema = w.register_msgdef("std_msgs/msg/String", "string data")
        w.write_message("/chatter", schema, {"data": "hello"}, log_time=1)
        w.finish()
    with pytest.raises(NotRsrlBagError, match=r"not an rsrl bag.*/chatter \[std_msgs/msg/String\]"):
        read_bag(path)


def with_run(msg, run_id):
    return {**msg, "run_id": run_id}


def test_two_runs_of_the_env_node_stay_apart(tmp_path):
    """Episode counters restart with each env node run; (run_id, env_id, episode) keeps the two
    runs' episode 0 apart, and each run is listed in the bag's metadata."""
    path = tmp_path / "two_runs.mcap"
    runs = [(0x0123456789ABCDEF, 1_700_000_000_000_000_000, 3),
            (0xFEDCBA9876543210, 1_700_000_100_000_000_000, 5)]
    with BagWriter(path) as w:
        for run_id, started_ns, length in runs:
            w.write_run(run_id, started_ns, env_kind="CartPole", num_envs=1)
            for t in range(length + 1):
                w.write_env_step(with_run(env_step(0, t, length), run_id))
                if t < length:
                    w.write_action(with_run(action(0, t), run_id))
            w.write_episode_summary(with_run(summary(0, length), run_id))
    c = read_bag(path)
    assert not c.problems, c.problems
    assert list(c.episodes) == [(runs[0][0], 0, 0), (runs[1][0], 0, 0)]
    assert c.run_ids == [runs[0][0], runs[1][0]]
    assert [int(r["run_id"]) for r in c.runs] == c.run_ids
    assert c.runs[1]["run_id_hex"] == "fedcba9876543210"
    assert c.runs[0]["started"].startswith("2023-11-14T22:13:20") and c.runs[0]["env_kind"] == "CartPole"
    for (run_id, _, length), ep in zip(runs, c.episodes.values()):
        assert ep.run_id == run_id and ep.steps == list(range(length + 1))
        assert ep.action_steps == list(range(length)) and ep.summary["episode_return"] == length
    assert [ep.run_id for ep in c.episodes_of(0, 0)] == c.run_ids
    assert c.returns_by_pole_length("eval") == {0.5: [3.0, 5.0]}


def test_a_bag_without_run_ids_reads_as_run_0_and_reports_a_reused_key(tmp_path):
    path = tmp_path / "old_style.mcap"
    with BagWriter(path) as w:   # the env node restarted, without run ids: episode 0 twice
        write_episode(w, 0, 3)
        write_episode(w, 0, 4)
    c = read_bag(path)
    assert list(c.episodes) == [(0, 0, 0)] and c.runs == []
    assert any("seen again after it ended" in p for p in c.problems)


def test_unfinished_episodes_are_told_apart_abandoned_or_cut_off(tmp_path):
    path = tmp_path / "abandoned.mcap"
    w = BagWriter(path)
    for t in range(3):                    # episode 0 abandoned at step 2 (an /env/reset)
        w.write_env_step(env_step(0, t, 10))
    write_episode(w, 1, 4)
    for t in range(3):                    # episode 2 in progress when the bag is read
        w.write_env_step(env_step(2, t, 10))
    w.end_episode()
    c = read_bag(path)
    assert c.truncated and not c.still_being_written
    assert c.unfinished_episodes() == {(0, 0, 0): "abandoned", (0, 0, 2): "cut off"}
    assert f"of {c.file_size}" in c.truncation_error and c.readable_bytes <= c.file_size
    w.close()


def test_a_bag_growing_while_it_is_read_is_reported_as_still_being_written(tmp_path, monkeypatch):
    import rsrl_eval_node.bag_reader as bag_reader

    path = tmp_path / "growing.mcap"
    w = BagWriter(path)
    write_episode(w, 0, 3)
    real_stream_reader = bag_reader.StreamReader

    def reader_while_the_recorder_goes_on(*args, **kwargs):
        write_episode(w, 1, 50)           # the recorder appends while we read
        return real_stream_reader(*args, **kwargs)

    monkeypatch.setattr(bag_reader, "StreamReader", reader_while_the_recorder_goes_on)
    c = read_bag(path)
    assert c.truncated and c.still_being_written
    assert "still being written" in c.truncation_error and "reading stopped" not in c.truncation_error
    assert c.episodes[(0, 0, 0)].finished
    w.close()


def test_a_split_recording_reads_as_one(tmp_path):
    from rsrl_eval_node.bag_writer import SplitBagWriter, part_path

    first = tmp_path / "split.mcap"
    run_id = 0x00000000DEADBEEF
    w = SplitBagWriter(BagWriter(first), max_episodes=2)
    w.write_run(run_id, 1_700_000_000_000_000_000)
    for ep, length in enumerate([3, 4, 5, 6, 7]):
        for t in range(length + 1):
            if not (ep == 4 and t == 0):  # (written early, below)
                w.write_env_step(with_run(env_step(ep, t, length), run_id))
            if t < length:
                w.write_action(with_run(action(ep, t), run_id))
        if ep == 3:   # the next episode's first steps land before episode 3's summary is written
            w.write_env_step(with_run(env_step(4, 0, 7), run_id))
        w.write_episode_summary(with_run(summary(ep, length), run_id))
    w.close()
    assert w.parts == [first, part_path(first, 2), part_path(first, 3)]
    assert part_path(first, 2).name == "split.part-2.mcap"
    c = read_bag(first)
    assert c.parts == [str(p) for p in w.parts] and not c.truncated and not c.problems, c.problems
    assert [k[2] for k in c.episodes] == [0, 1, 2, 3, 4]
    assert c.returns_by_pole_length("eval") == {0.5: [3.0, 4.0, 5.0, 6.0, 7.0]}
    assert c.episodes[(run_id, 0, 4)].steps == list(range(8))   # joined across parts 2 and 3
    assert [int(r["run_id"]) for r in c.runs] == [run_id]        # each part repeats it: listed once
    assert w.message_count == sum(c.message_counts.values())
    alone = read_bag(part_path(first, 3), whole_set=False)       # every part is a valid bag alone
    assert [k[2] for k in alone.episodes] == [4] and alone.runs[0]["run_id"] == str(run_id)
    assert read_bag(first, whole_set=False).parts == [str(first)]


def test_the_recorders_codec_encoder_writes_mcap_ros2s_bytes():
    """The writer encodes EnvStep, Action, EpisodeSummary and JointState with rsrl_common.cdr
    (faster, so the recorder keeps up with the loop); the bytes must be mcap_ros2's, which stays
    the encoder of RiskReport and of a plain dict that leaves fields out."""
    import random

    from mcap_ros2._dynamic import serialize_dynamic
    from sensor_msgs.msg import JointState
    from test_cdr import random_message

    from rsrl_eval_node.bag_writer import CodecEncoder, to_plain
    from rsrl_msgs.msg import Action, EnvStep, EpisodeSummary
    rng = random.Random(4)
    for msg_class in (EnvStep, Action, EpisodeSummary, JointState):
        name = f"{msg_class.__module__.split('.')[0]}/msg/{msg_class.__name__}"
        dynamic = serialize_dynamic(name, ros2_schemas.build_schema_text(name))[name]
        encoder = CodecEncoder.for_schema(name, dynamic)
        assert isinstance(encoder, CodecEncoder), name
        for _ in range(200):
            plain = to_plain(random_message(msg_class, rng))
            assert encoder(plain) == dynamic(plain), (name, plain)
        del plain["header"]["frame_id"]                    # a field left out: the dynamic encoder's defaults
        assert encoder(plain) == dynamic(plain)
    report = ros2_schemas.RISK_REPORT
    dynamic = serialize_dynamic(report, ros2_schemas.build_schema_text(report))[report]
    assert CodecEncoder.for_schema(report, dynamic) is dynamic   # sequence<RiskRow>: not the codec's
