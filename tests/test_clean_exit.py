"""Every stop path ends with the right exit code and no abort at interpreter exit.

`rsrl demo` used to end with "terminate called without an active exception" (exit 134) in about
one run in four: its watcher thread was still inside rcl_wait when the node and the context were
destroyed. The demo is run RSRL_DEMO_EXIT_RUNS times (default 2 here, 7-20 s each; the issue's
check is RSRL_DEMO_EXIT_RUNS=20, about 2.5 min on an idle 2-core machine).
"""
import json
import os
import signal

import psutil
import pytest
from ros_support import Process, node_executable, start_node, wait_for

DEMO_RUNS = int(os.environ.get("RSRL_DEMO_EXIT_RUNS", "2"))
TINY_DEMO = ["--train-episodes", "3", "--eval-episodes", "2", "--pole-lengths", "0.5"]
ABORT = "terminate called"


def demo(tmp_path, name, *extra):
    return Process([node_executable("rsrl_bringup", "rsrl"), "demo", *TINY_DEMO,
                    "--bag-dir", str(tmp_path / "bags"), *extra], tmp_path / f"{name}.log")


def test_a_finished_demo_exits_0_every_time(tmp_path):
    codes = []
    for i in range(DEMO_RUNS):
        run = demo(tmp_path, f"demo{i}")
        try:
            run.popen.wait(180)
        finally:
            run.kill()
        out = run.output
        codes.append(run.popen.returncode)
        assert ABORT not in out, out[-2000:]
        assert run.popen.returncode == 0, (codes, out[-3000:])
        assert "CVaR_0.1" in out and "eval finished with exit code 0" in out
        # a normal end is quiet: the evaluator's exit_when_done once logged FATAL and a traceback
        # (SystemExit raised in a callback, which the EventsExecutor reports before passing it on)
        logs = [log.read_text() for log in (tmp_path / "bags").glob("demo_*.log")]   # every node's output
        assert logs
        for text in [out, *logs]:
            assert "FATAL" not in text and "Traceback" not in text and "Error occurred" not in text, text[-3000:]
    assert codes == [0] * DEMO_RUNS


@pytest.mark.parametrize("signum, code", [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_a_stopped_demo_stops_every_node_and_does_not_abort(tmp_path, signum, code):
    run = demo(tmp_path, "demo_stopped", "-p", "agent:max_episodes:=1000000")
    try:
        wait_for(lambda: "train episode 2:" in run.output, 120, "training to be under way", poll=0.2)
        children = psutil.Process(run.popen.pid).children(recursive=True)
        assert len(children) >= 3, [c.cmdline() for c in children]
        os.kill(run.popen.pid, signum)
        run.popen.wait(60)
        out = run.output
        assert run.popen.returncode == code, out[-3000:]
        assert ABORT not in out and "SIGKILL" not in out, out[-3000:]
        gone, alive = psutil.wait_procs(children, timeout=5)
        assert not alive, [p.cmdline() for p in alive]
        [log] = (tmp_path / "bags").glob("demo_*.log")   # every node's full output
        assert "closed " in log.read_text()  # the evaluator closed its bag on the way out
        # stopped during training: no eval episode, yet the report names the agent's algorithm
        [report] = (tmp_path / "bags").glob("*.json")
        written = json.loads(report.read_text())
        assert written["num_episodes"] == 0 and written["train_episodes_seen"] >= 2
        assert (written["algorithm"], written["beta"]) == ("r_reinforce", -0.1)
    finally:
        run.kill()


def test_a_node_stopped_by_sigterm_exits_0(tmp_path):
    env = start_node("rsrl_env_node", "env_node", tmp_path, ["-p", "env:=CartPole"], name="env_term")
    try:
        wait_for(lambda: "run id" in env.output, 60, "the env node to start", process=env)
        os.killpg(env.popen.pid, signal.SIGTERM)
        env.popen.wait(30)
        assert env.popen.returncode == 0, env.output[-2000:]
        assert "shutting down after" in env.output and ABORT not in env.output
    finally:
        env.kill()


def test_the_test_harness_kill_leaves_no_node_running(tmp_path):
    """Process.kill() (what every test's finally does when something went wrong) takes the
    launcher's nodes with it, though each runs in a process group of its own. A CI run once lost
    9 tests to a killed demo's env/agent/eval nodes that kept publishing on /env/step."""
    run = demo(tmp_path, "demo_killed", "-p", "agent:max_episodes:=1000000")
    try:
        wait_for(lambda: len(psutil.Process(run.popen.pid).children(recursive=True)) >= 3, 60,
                 "the demo's nodes", poll=0.2)
        children = psutil.Process(run.popen.pid).children(recursive=True)
    finally:
        run.kill()
    gone, alive = psutil.wait_procs(children, timeout=5)
    assert not alive, [p.cmdline() for p in alive]


def test_a_killed_launcher_takes_its_nodes_with_it(tmp_path):
    """SIGKILL of `rsrl demo` itself (no chance to forward a signal): each node, though in a
    process group of its own, gets SIGTERM from the kernel (PR_SET_PDEATHSIG) and stops."""
    run = demo(tmp_path, "demo_launcher_killed", "-p", "agent:max_episodes:=1000000")
    children = []
    try:
        wait_for(lambda: "train episode 2:" in run.output, 120, "training to be under way", poll=0.2)
        children = psutil.Process(run.popen.pid).children(recursive=True)
        assert len(children) >= 3, [p.cmdline() for p in children]
        os.kill(run.popen.pid, signal.SIGKILL)            # the launcher only, not its nodes
        run.popen.wait(10)
        gone, alive = psutil.wait_procs(children, timeout=30)
        assert not alive, [p.cmdline() for p in alive]
    finally:
        run.kill()
        for child in children:      # no longer the harness's descendants once the launcher died
            try:
                child.kill()
            except psutil.NoSuchProcess:
                pass


def test_the_harness_finds_an_orphaned_node_by_its_session_marker(tmp_path):
    """A process whose parent died is reparented to init, out of reach of kill_descendants; the
    module guard still finds it by the session marker every test process inherits."""
    import subprocess
    import sys

    from ros_support import SESSION_MARKER, kill_session_orphans

    env = {**os.environ, SESSION_MARKER: f"orphan-test-{os.getpid()}"}
    fork_and_leave = "import os, time\nif os.fork():\n    os._exit(0)\nprint(os.getpid(), flush=True)\ntime.sleep(300)\n"
    parent = subprocess.Popen([sys.executable, "-c", fork_and_leave], stdout=subprocess.PIPE, env=env, text=True)
    orphan = psutil.Process(int(parent.stdout.readline()))
    parent.wait(10)
    try:
        assert os.getpid() not in [p.pid for p in orphan.parents()]   # not our descendant any more
        killed = kill_session_orphans(env[SESSION_MARKER])
        assert len(killed) == 1 and "time.sleep(300)" in killed[0], killed
        assert not orphan.is_running() or orphan.status() == psutil.STATUS_ZOMBIE
    finally:
        if orphan.is_running():
            orphan.kill()


def test_the_demo_asks_again_when_the_evaluator_has_not_seen_an_eval_episode_yet():
    """The demo and the evaluator receive each EpisodeSummary on their own subscriptions: under
    load the demo saw the first eval episode first, the evaluator refused ("the agent is
    training") and the demo used to wait for ever. Now it asks again at the next eval episode,
    and a refusal that persists fails it."""
    from rsrl_bringup.demo import SweepStarter

    sweep = SweepStarter(attempts=3)
    assert sweep.should_request() and not sweep.should_request()   # one request in flight at a time
    sweep.answered(False, "the agent is training")
    assert sweep.failure is None and sweep.should_request()          # asked again at the next episode
    sweep.answered(True, "sweep started")
    assert sweep.started and not sweep.should_request()

    stubborn = SweepStarter(attempts=3)
    for _ in range(3):
        assert stubborn.should_request()
        stubborn.answered(False, "the agent is training")
    assert not stubborn.should_request() and "refused the sweep 3 times" in stubborn.failure


def test_launcher_wait_gives_up_with_a_reason():
    from rsrl_bringup.launch_graph import Launcher, NodeSpec

    said = []
    launcher = Launcher([NodeSpec("eval", "rsrl_eval_node", "eval_node", "rsrl_eval", {})])
    launcher.say = said.append
    assert launcher.wait("eval", give_up=lambda: "the evaluator refused the sweep") == 1
    assert said == ["[rsrl] the evaluator refused the sweep; stopping the graph"]

