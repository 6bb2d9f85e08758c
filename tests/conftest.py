"""Test-wide setup.

DDS must stay on this machine: discovery is limited to localhost and every test session gets
a ROS_DOMAIN_ID no one else on it uses *before* anything imports rclpy (child processes inherit both).
The pure cores are imported straight from src/ so their tests need no colcon build.
"""
import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
# inherited by every process a test starts, so that even an orphaned node can be found; each
# pytest-xdist worker is a session of its own (else one worker would kill the other's nodes)
if "PYTEST_XDIST_WORKER" in os.environ or "RSRL_TEST_SESSION" not in os.environ:
    os.environ["RSRL_TEST_SESSION"] = f"{os.getpid()}-{os.urandom(4).hex()}"

for pkg in ("rsrl_common", "rsrl_env_node", "rsrl_agent_node", "rsrl_eval_node", "rsrl_bringup"):
    path = str(REPO / "src" / pkg)
    if path not in sys.path:
        sys.path.insert(0, path)

# A domain id of our own: RSRL_TEST_DOMAIN_ID if you set one, else a domain no DDS participant on
# this machine uses, held for the whole session (see rsrl_common.dds_domain for how and why).
from rsrl_common.dds_domain import claim_for_session  # noqa: E402

DOMAIN_CLAIM = claim_for_session("RSRL_TEST_DOMAIN_ID")

# A node started without a bag_dir records to $RSRL_ROOT/bags (eval_node's default): in tests that
# is a session directory outside the repository, so that no test leaves a bag in the repo's bags/.
import tempfile  # noqa: E402

os.environ["RSRL_ROOT"] = tempfile.mkdtemp(prefix="rsrl-test-root-")


# Every Rerun viewer and `rerun` CLI command a test starts inherits a config of its own with usage
# analytics, the update check and the welcome screen's download off: nothing leaves the machine
# (rsrl_bringup.viewer; tests/test_confinement.py checks it with a packet capture).
def _quiet_viewer_home() -> None:
    import atexit
    import shutil
    import tempfile

    home = tempfile.mkdtemp(prefix="rsrl-test-viewer-")
    atexit.register(shutil.rmtree, home, ignore_errors=True)
    try:
        from rsrl_bringup.viewer import quiet_viewer_environment

        quiet = quiet_viewer_environment(Path(home))
    except (ImportError, OSError, subprocess.SubprocessError):   # no rerun-sdk: no viewer to quiet
        return
    for name in ("XDG_CONFIG_HOME", "XDG_DATA_HOME", "XDG_RUNTIME_DIR"):
        os.environ[name] = quiet[name]


_quiet_viewer_home()


def pytest_report_header(config):
    how = "claimed free" if DOMAIN_CLAIM is not None else "from RSRL_TEST_DOMAIN_ID"
    return f"ROS_DOMAIN_ID={os.environ['ROS_DOMAIN_ID']} ({how}), ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST"


import shutil  # noqa: E402

import pytest  # noqa: E402


def _repo_state():
    """(git status --porcelain lines, files in bags/): what the tests must leave as they found it."""
    try:
        status = subprocess.run(["git", "status", "--porcelain", "--untracked-files=all"], cwd=REPO,
                                capture_output=True, text=True, timeout=60).stdout.splitlines()
    except (OSError, subprocess.SubprocessError):
        status = []
    bags = sorted(p.name for p in (REPO / "bags").iterdir()) if (REPO / "bags").is_dir() else []
    return set(status), set(bags)


_STATE_AT_START = _repo_state()


def pytest_sessionfinish(session, exitstatus):
    """The tests leave the repository clean: nothing new in `git status --porcelain` and in bags/
    (which holds only its README) at the end of the session than at its start; else the session
    fails, naming what was left."""
    status, bags = _repo_state()
    new_status, new_bags = sorted(status - _STATE_AT_START[0]), sorted(bags - _STATE_AT_START[1])
    shutil.rmtree(os.environ["RSRL_ROOT"], ignore_errors=True)
    if new_status or new_bags:
        sys.stderr.write("\n[conftest] the tests left the repository unclean:\n"
                         + "".join(f"  git status: {line}\n" for line in new_status)
                         + "".join(f"  bags/{name}\n" for name in new_bags))
        session.exitstatus = pytest.ExitCode.TESTS_FAILED


@pytest.fixture(autouse=True, scope="module")
def no_process_outlives_its_module():
    """A test that fails half-way may leave nodes running (e.g. a killed launcher's children, which
    run in process groups of their own); in the session's one DDS domain they would answer the
    next module's topics and parameter calls. After each module (and its module-scoped graphs),
    every process this pytest started and that still runs is killed, and named on stderr: its
    descendants, and processes outside its tree that carry this session's RSRL_TEST_SESSION
    (nodes reparented to init when their launcher died)."""
    yield
    from ros_support import SESSION_MARKER, kill_descendants, kill_session_orphans

    for cmdline in kill_descendants(os.getpid()) + kill_session_orphans(os.environ[SESSION_MARKER]):
        sys.stderr.write(f"\n[conftest] killed a process left running by this module: {cmdline}\n")
