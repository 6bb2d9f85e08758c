"""`rsrl sweep --ray`: the sweep sharded over a (local) Ray cluster gives the local run's numbers.

Every test compares against one local run of the same small sweep (quick preset, 2 seeds): the
Ray run's table.csv must be the same text and its training curves the same arrays, also after a
worker is killed mid-shard and after a Ctrl-C and a resume. The local Ray instance binds to
127.0.0.1; a capture on every other interface finds no packet while it runs. Each Ray run costs a
cluster start-up (~30 s), so one run checks the kill, the numbers and the loopback together.
"""
from __future__ import annotations

import json
import os
import signal
import time
from pathlib import Path

import numpy as np
import psutil
import pytest
from packet_capture import FrameCapture, up_interfaces
from ros_support import Process, node_executable, wait_for

CONFIG = {"seeds": 2, "train_episodes": 150, "test_episodes": 8, "selection_window": 5,
          "moving_average": 5, "checkpoint_every": 20}
SHARDS = 3   # r_reinforce whole (see ray_sweep.RUN_WHOLE) + r_ac in 2 shards of one seed


def sweep(tmp_path: Path, out: Path, *extra: str, name: str) -> Process:
    config = tmp_path / "config.json"
    config.write_text(json.dumps(CONFIG))
    return Process([node_executable("rsrl_bringup", "rsrl"), "sweep", "--quick", "--config", str(config),
                    "--out", str(out), "--progress-period", "0", *extra], tmp_path / f"{name}.log")


def finish(run: Process, timeout: float = 240) -> str:
    wait_for(lambda: not run.alive(), timeout, f"{run.args[-1]} to finish", poll=0.2)
    assert run.popen.returncode == 0, run.output[-3000:]
    return run.output


def assert_same_results(out: Path, reference: Path) -> None:
    assert (out / "table.csv").read_text() == (reference / "table.csv").read_text()
    with np.load(out / "curves.npz") as a, np.load(reference / "curves.npz") as b:
        assert sorted(a.files) == sorted(b.files)
        for key in a.files:
            np.testing.assert_array_equal(a[key], b[key], err_msg=key)


@pytest.fixture(scope="module")
def local_run(tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp("local")
    finish(sweep(tmp, tmp / "out", name="local"))
    return tmp / "out"


def listening_addresses(pid: int) -> set:
    """(process name, address) of every listening TCP socket of pid and its descendants."""
    found = set()
    try:
        procs = [psutil.Process(pid), *psutil.Process(pid).children(recursive=True)]
    except psutil.NoSuchProcess:
        return found
    for proc in procs:
        try:
            for c in proc.net_connections(kind="tcp"):
                if c.status == psutil.CONN_LISTEN:
                    found.add((proc.name(), c.laddr.ip))
        except (psutil.NoSuchProcess, psutil.AccessDenied):
            continue
    return found


LOOPBACK = {"127.0.0.1", "::1", "::ffff:127.0.0.1"}


def _shard_workers():
    found = []
    for proc in psutil.process_iter(["cmdline"]):
        cmdline = proc.info["cmdline"] or []
        if cmdline and cmdline[0].startswith("ray::run_shard"):
            found.append(proc)
    return found


def test_ray_sweep_with_a_killed_worker_equals_the_local_sweep_and_stays_on_loopback(tmp_path, local_run):
    """One Ray run (each costs a cluster start-up): a worker killed mid-shard is retried, the table
    is still the local run's, and no packet leaves loopback while it runs (the packet capture needs
    root; without it only the listening sockets are checked)."""
    captures = {name: FrameCapture(name) for name in up_interfaces()} if os.geteuid() == 0 else {}
    listening = set()
    killed = False
    try:
        run = sweep(tmp_path, tmp_path / "out", "--ray", "--shard-seeds", "1", name="ray")
        while run.alive():   # what Ray's processes listen on, sampled while they run
            listening |= listening_addresses(run.popen.pid)
            workers = [] if killed else _shard_workers()
            if workers:
                time.sleep(0.5)      # mid-shard: a shard here takes seconds
                workers[0].kill()
                workers[0].wait(10)
                killed = True
            time.sleep(0.05 if not killed else 0.2)
        out = finish(run)
    finally:
        run.kill()
        counts = {name: c.close() for name, c in captures.items()}
    assert killed, "no shard worker was seen to kill"
    assert f"{SHARDS} shards of 1 seed(s) (cartpole_r_reinforce whole" in out, out[-3000:]
    assert out.count(" done on ") == SHARDS, out[-3000:]
    assert_same_results(tmp_path / "out", local_run)
    if captures:
        assert counts.pop("lo") > 0, "the capture saw nothing on loopback: it does not work"
        assert all(n == 0 for n in counts.values()), counts
    assert {name for name, _ in listening} >= {"gcs_server", "raylet"}, listening
    assert {ip for _, ip in listening} <= LOOPBACK, listening


def test_ctrl_c_keeps_finished_shards_and_a_rerun_skips_them(tmp_path, local_run):
    out_dir = tmp_path / "out"
    first = sweep(tmp_path, out_dir, "--ray", "--shard-seeds", "1", name="ray_first")
    try:
        wait_for(lambda: " done on " in first.output, 120, "a first finished shard", poll=0.05, process=first)
        os.kill(first.popen.pid, signal.SIGINT)            # Ctrl-C to the driver
        first.popen.wait(60)
    finally:
        first.kill()
    assert first.popen.returncode == 130, first.output[-3000:]
    assert "[ray] stopped:" in first.output and "the same command resumes" in first.output
    wait_for(lambda: not _shard_workers(), 30, "the running shards to stop")   # cancelled, not left running
    kept = sorted(p.name for p in out_dir.glob("*/shards/*.npz"))
    assert 1 <= len(kept) < SHARDS, kept
    second = sweep(tmp_path, out_dir, "--ray", "--shard-seeds", "1", name="ray_second")
    out = finish(second)
    assert f"{len(kept)} already done, {SHARDS - len(kept)} to run" in out, out[-3000:]
    assert out.count(" done on ") == SHARDS - len(kept)
    assert_same_results(out_dir, local_run)


def test_shards_cover_every_agent_once_and_reinforce_groups_stay_whole():
    import copy

    from rsrl_research import engine, presets, ray_sweep
    preset = copy.deepcopy(presets.PRESETS["quick"])
    preset["seeds"] = 5
    specs = engine.group_specs(preset, ["CartPole"])
    shards = ray_sweep.plan_shards(specs, 2)
    assert [(s.group.algorithm, s.first_seed, s.seeds) for s in shards] == [
        ("r_reinforce", 0, 5), ("r_ac", 0, 2), ("r_ac", 2, 2), ("r_ac", 4, 1)]
    for spec in specs:
        rows = np.concatenate([ray_sweep.shard_rows(s) for s in shards if s.group is spec])
        assert sorted(rows.tolist()) == list(range(spec.K))
        for s in (s for s in shards if s.group is spec):   # the same agent seeds, lrs and betas
            full = spec.agents()
            for local, k in zip(s.spec.agents(), ray_sweep.shard_rows(s)):
                assert (local["seed"], local["lr"], local["beta"]) == (full[k]["seed"], full[k]["lr"], full[k]["beta"])
    # about one shard per CPU: r_reinforce takes one, r_ac gets the others
    assert ray_sweep.default_seeds_per_shard(specs, cpus=2) == 5
    assert ray_sweep.default_seeds_per_shard(specs, cpus=4) == 2
    assert ray_sweep.default_seeds_per_shard(specs, cpus=64) == 1
