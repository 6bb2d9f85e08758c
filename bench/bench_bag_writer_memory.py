"""Memory the MCAP bag writer keeps per recorded episode, with its compact chunk index and without.

The writer closes a chunk at each episode end (and again at its summary) so that a crash loses no
finished episode; mcap's Writer keeps an index record of every chunk until finish(). Side by side,
same run: BagWriter as shipped (CompactChunkIndexes) and the same writer with mcap's own
List[ChunkIndex] put back. Each writes --episodes 5-step CartPole episodes (EnvStep + Action per
step, one EpisodeSummary) after a warm-up of 200; the figure is the growth of the Python heap
(tracemalloc, after gc) per episode, and the ratio of the two. The bag read back must have every
episode in both cases. bench_long_run.py measures the evaluator node's RSS over 1M steps.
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


def heap_per_episode(episodes: int, compact: bool, directory: Path) -> dict:
    from test_bag import write_episode

    from rsrl_eval_node.bag_reader import read_bag
    from rsrl_eval_node.bag_writer import BagWriter

    path = directory / ("compact.mcap" if compact else "mcap_list.mcap")
    writer = BagWriter(path)
    if not compact:
        writer._mcap._Writer__chunk_indices = []   # mcap's own list of ChunkIndex records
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
        compact = heap_per_episode(args.episodes, True, Path(tmp))
        listed = heap_per_episode(args.episodes, False, Path(tmp))
    ratio = listed["bytes_per_episode"] / compact["bytes_per_episode"]
    print(f"writer heap per episode: compact chunk index {compact['bytes_per_episode']:.0f} B, "
          f"mcap's list {listed['bytes_per_episode']:.0f} B ({ratio:.1f}x); "
          f"episodes read back {compact['episodes_read_back']} / {listed['episodes_read_back']} "
          f"of {compact['episodes_written']}")
    result = {"episodes": args.episodes, "compact": compact, "mcap_list": listed, "ratio": ratio}
    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(json.dumps(result, indent=2) + "\n")
    ok = all(r["episodes_read_back"] == r["episodes_written"] and not r["problems"] for r in (compact, listed))
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
