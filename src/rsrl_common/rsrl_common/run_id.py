"""Run ids: what tells two runs of the environment node apart (no rclpy).

The env node's episode counters restart at 0 every time it starts, so (env_id, episode) alone
repeats across restarts and a recording that spans one would merge different episodes. The
node draws a random 64-bit run id when it starts and stamps it, with the start time, on every
EnvStep; the agent copies it into its Action and EpisodeSummary messages; the evaluator, the
bag reader and the replay key an episode by (run_id, env_id, episode).

0 is reserved for "no run id": messages and bags recorded before run ids existed read as run 0.
"""
from __future__ import annotations

import secrets

NO_RUN_ID = 0


def new_run_id() -> int:
    """A random nonzero unsigned 64-bit integer (2^-64 collision odds per pair of runs)."""
    while True:
        value = secrets.randbits(64)
        if value != NO_RUN_ID:
            return value


def run_id_text(run_id: int) -> str:
    """The id as people read it in logs and reports: 16 hex digits."""
    return f"{int(run_id):016x}"
