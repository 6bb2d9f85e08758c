"""`rsrl replay`'s recording opens complete (issue 32, item 11): every per-frame series is logged
as whole columns (rr.send_columns), so the .rrd holds a few large chunks, not one per frame, and
`rerun rrd optimize` has nothing left to merge. (A recording of many small chunks is what made the
viewer first draw an empty learning curve; bench/bench_replay_load.py times the drawing.)"""
from __future__ import annotations

import re
import subprocess

from test_replay import record_run, run_replay

PHASES = [("train", 0.5, 60), ("eval", 0.3, 30), ("eval", 0.8, 30)]   # ~2,500 random-policy frames


def rrd_stats(rrd) -> tuple[int, int, dict]:
    from rsrl_bringup.viewer import rerun_binary

    text = subprocess.run([rerun_binary(), "rrd", "stats", str(rrd)], capture_output=True, text=True,
                          timeout=60, check=True).stdout
    def number(name):   # printed with (narrow) spaces between thousands
        return int(re.sub(r"\D", "", re.search(rf"^{name} = (.*)$", text, re.M).group(1)))

    chunks, rows = number("num_chunks"), number("num_rows")
    per_entity = {m.group(1): int(m.group(2)) for m in re.finditer(r"^(/[^\s:]+): (\d+)$", text, re.M)}
    return chunks, rows, per_entity


def test_replay_writes_each_series_as_a_few_large_chunks(tmp_path):
    bag = record_run(tmp_path / "run.mcap", "CartPole", PHASES, seed=3)
    code, out, err = run_replay(bag, "-o", tmp_path / "run.rrd")
    assert code == 0, err
    frames = int(re.search(r"steps in (\d+) frames", out).group(1))
    assert frames > 1000, out
    chunks, rows, per_entity = rrd_stats(tmp_path / "run.rrd")
    assert rows > 5 * frames, (rows, frames)              # several series of one row per frame
    for entity in ("/plots/env_0/pole_angle", "/plots/env_0/return", "/system/env_0/pole"):
        assert per_entity[entity] <= 2, (entity, per_entity[entity])   # static style + one column chunk
    assert chunks < 100, chunks
    # nothing for the compactor to do: optimize leaves the chunk count as it is
    from rsrl_bringup.viewer import rerun_binary

    optimized = tmp_path / "run.optimized.rrd"
    subprocess.run([rerun_binary(), "rrd", "optimize", str(tmp_path / "run.rrd"), "-o", str(optimized)],
                   capture_output=True, timeout=60, check=True)
    assert rrd_stats(optimized)[0] >= chunks
