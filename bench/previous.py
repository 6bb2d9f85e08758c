"""Run a benchmark measurement on another git revision of the code, side by side with this one.

`git archive REV src` is unpacked once into /tmp/rsrl-src-<rev>/ (nothing is added to the work
tree or to git's worktree list); a measurement runs in a fresh Python process whose sys.path
starts with that tree's packages (or with this checkout's src/, for the current code), so the
two implementations never share a process. Used by bench_training.py and bench_algorithms.py:

    python bench/bench_algorithms.py --previous b710308     # b710308: the last hand-derived core
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import tarfile
import tempfile
from pathlib import Path
from typing import List, Optional

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ("rsrl_common", "rsrl_agent_node", "rsrl_env_node")
# the hand-derived batched core this benchmark's "previous" column measures by default
DEFAULT_PREVIOUS = "b710308"


def source_tree(revision: Optional[str]) -> Path:
    """The src/ directory of `revision` (None: this checkout's own src/)."""
    if revision is None:
        return REPO / "src"
    commit = subprocess.run(["git", "-C", str(REPO), "rev-parse", "--short", revision], check=True,
                            capture_output=True, text=True).stdout.strip()
    root = Path(tempfile.gettempdir()) / f"rsrl-src-{commit}"
    if not (root / "src").is_dir():
        root.mkdir(parents=True, exist_ok=True)
        archive = subprocess.run(["git", "-C", str(REPO), "archive", "--format=tar", commit, "src"],
                                 check=True, capture_output=True).stdout
        with tempfile.TemporaryFile() as f:
            f.write(archive)
            f.seek(0)
            with tarfile.open(fileobj=f) as tar:
                tar.extractall(root, filter="data")
    return root / "src"


def add_to_path(src: Path) -> None:
    """Put the packages of a src/ tree first on sys.path (call before importing them)."""
    for package in reversed(PACKAGES):
        sys.path.insert(0, str(src / package))


def measure_in_subprocess(script: Path, src: Path, args: List[str]) -> dict:
    """Run `script --worker --src SRC ARGS...`; it prints one JSON object as its last line."""
    env = dict(os.environ, PYTHONPATH="")   # the colcon-installed packages must not shadow src
    out = subprocess.run([sys.executable, str(script), "--worker", "--src", str(src), *args], env=env,
                         check=True, capture_output=True, text=True)
    return json.loads(out.stdout.strip().splitlines()[-1])
