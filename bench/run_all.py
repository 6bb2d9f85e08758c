"""`make bench`: run every benchmark in bench/ and merge their figures into bench/out/bench.json.

Each bench_*.py prints its own figures and writes bench/out/<name>.json; a benchmark's "targets"
list ({name, ratio, target, met}) is a figure measured against its reference in the same run.
This prints all targets side by side at the end. Pass names to run a subset:
    python bench/run_all.py training algorithms
"""
from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

BENCH = Path(__file__).resolve().parent
OUT = BENCH / "out"


def main(argv: list[str]) -> int:
    scripts = sorted(BENCH.glob("bench_*.py"))
    if argv:
        scripts = [s for s in scripts if s.stem.removeprefix("bench_") in argv]
    OUT.mkdir(exist_ok=True)
    merged, failed = {}, []
    for script in scripts:
        name = script.stem.removeprefix("bench_")
        out = OUT / f"{name}.json"
        print(f"\n=== {name} ({script.name}) ===", flush=True)
        start = time.monotonic()
        code = subprocess.call([sys.executable, str(script), "--json", str(out)])
        elapsed = time.monotonic() - start
        if code != 0 or not out.exists():
            failed.append(name)
            print(f"--- {name} failed (exit {code})")
            continue
        merged[name] = {"wall_seconds": elapsed, **json.loads(out.read_text())}
    (OUT / "bench.json").write_text(json.dumps(merged, indent=2))

    print("\n=== targets (each a ratio measured against its reference in the same run) ===")
    for result in merged.values():
        for t in result.get("targets", []):
            mark = "met" if t.get("met") else "NOT met"
            print(f"{t['name']:64s} {t['ratio']:8.2f}x  target {t['target']:g}x  {mark}")
    print(f"\nwrote {OUT / 'bench.json'}" + (f"; failed: {', '.join(failed)}" if failed else ""))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
