"""Memory the MCAP bag writer keeps per recorded episode, and what a split part bounds it to.

The writer closes a chunk at each episode end (and again at its summary, mcap's public
Writer.flush()) so that a crash loses no finished episode; mcap's Writer keeps an index record of
every chunk until finish(). The writer writes --episodes 5-step CartPole episodes (EnvStep + Action
per step, one EpisodeSummary) after a warm-up of 200; the figure is the growth of the Python heap
(tracemalloc, after gc) per episode, and that times the evaluator's default max_bag_episodes (a
part is finished after that many episodes, which frees its index). The bag read back must have
every episode. bench_long_run.py measures the evaluator node's RSS over 1M steps.
Usage: source env.sh; python bench/bench_bag_writer_memory.py [--episodes 3000] [--json bench/out/bag_writer_memory.json]
"""
from __future__ import annotations

import argparse
import gc
import json
import sys
import tempfile
import tracemalloc
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
for pkg in ("rsrl_common", "rsrl_eval_node"):
    sys.path.insert(0, str(REPO / "src" / pkg))
sys.path.insert(0, str(REPO / "tests"))

WARMUP = 200
MAX_BAG_EPISODES = 5000   # the evaluator's default


def heap_per_episode(episodes: int, directory: Path) -> dict:
    from test_bag import write_episode

    from rsrl_eval_node.bag_reader import read_bag
    from rsrl_eval_node.bag_writer import BagWriter

    path = directory / "episodes.mcap"
    writer = BagWriter(path)
    for ep in range(WARMUP):
        write_episode(writer, ep, 5)
    gc.collect()
    tracemalloc.start()
    before = tracemalloc.get_traced_memory()[0]
    for ep in range(WARMUP, WARMUP + episodes):
        write_episode(writer, ep, 5)
    gc.collect()
    grown = tracemalloc.get_traced_memory()[0] - before
    tracemalloc.stop()
    writer.close()
    contents = read_bag(path)
    return {"bytes_per_episode": grown / episodes, "episodes_read_back": len(contents.episodes),
            "episodes_written": WARMUP + episodes, "problems": contents.problems[:3]}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=3000)
    parser.add_argument("--json", default=str(REPO / "bench" / "out" / "bag_writer_memory.json"))
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        measured = heap_per_episode(args.episodes, Path(tmp))
    part = measured["bytes_per_episode"] * MAX_BAG_EPISODES
    print(f"writer heap per episode: {measured['bytes_per_episode']:.0f} B; a part of {MAX_BAG_EPISODES} "
          f"episodes (max_bag_episodes) holds at most {part / 1e6:.1f} MB of index; episodes read back "
          f"{measured['episodes_read_back']} of {measured['episodes_written']}")
    result = {"episodes": args.episodes, **measured, "max_bag_episodes": MAX_BAG_EPISODES, "part_bytes": part}
    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(json.dumps(result, indent=2) + "\n")
    ok = measured["episodes_read_back"] == measured["episodes_written"] and not measured["problems"]
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
