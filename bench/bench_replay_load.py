"""How long the Rerun viewer takes to draw a replay's learning curve: `rsrl replay`'s .rrd as written
vs the same recording compacted by `rerun rrd optimize`, side by side in one run.

    python bench/bench_replay_load.py [BAG.mcap] [--runs 2] [--keep DIR] [--json OUT]

Without BAG it uses the newest bag under bags/ (`make demo` writes one), and says so.

It replays BAG (`rsrl replay BAG -o OUT.rrd`), compacts a copy, then opens each in the real
viewer, headless (`rerun --headless`, Mesa's software Vulkan; a private port on 127.0.0.1 and
the quiet viewer config of rsrl_bringup.viewer: nothing leaves the machine), and screenshots its
learning-curve view (rerun.experimental.ViewerClient.save_screenshot) again and again, from the
moment it is asked to open the file. The curve counts as drawn when its training diamonds (light-grey pixels
in the view's left half) reach 95 % of what it shows once five shots in a row are the same. Prints the
seconds from open to that point, writes the first, drawn and settled shots as PNGs (--keep)
and JSON to bench/out/replay_load.json. Needs mesa-vulkan-drivers (as rerun-screenshot does).
"""
from __future__ import annotations

import argparse
import json
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "src" / "rsrl_bringup"))
from rsrl_bringup.viewer import quiet_viewer_environment, rerun_binary  # noqa: E402

WINDOW = (1600, 1000)
SETTLE_SECONDS = 60.0   # at most; stops once five shots in a row are the same


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def curve_pixels(png: Path) -> int:
    """Light-grey pixels in the left half of a screenshot of the learning-curve view: the training
    episodes' diamonds (the axes, grid and background are darker; the title, tick labels and the
    viewer's notices at the right are cut off)."""
    from PIL import Image

    a = np.asarray(Image.open(png).convert("RGB"), dtype=np.int16)
    a = a[30:-30, 70:int(0.55 * a.shape[1])]
    spread, bright = a.max(axis=2) - a.min(axis=2), a.max(axis=2)
    return int(((spread < 25) & (bright > 140)).sum())


def load_time(rrd: Path, keep: Path | None, label: str) -> dict:
    """Open `rrd` in a headless viewer and screenshot its learning-curve view every ~0.3 s."""
    from rerun.experimental import ViewerClient

    from rsrl_bringup.viewer import wait_until_listening

    work = Path(tempfile.mkdtemp(prefix="rsrl-bench-viewer-"))
    env = quiet_viewer_environment(work / "home")
    env.setdefault("WGPU_BACKEND", "vulkan")
    port = free_port()
    viewer = subprocess.Popen([rerun_binary(), "--headless", "--bind", "127.0.0.1", "--port", str(port),
                               "--window-size", f"{WINDOW[0]}x{WINDOW[1]}", "--memory-limit", "25%"],
                              env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    shots = []   # (seconds since open, coloured pixels, png)
    try:
        reason = wait_until_listening(viewer, "127.0.0.1", port, 30)
        assert reason is None, reason
        client = ViewerClient.connect(f"rerun+http://127.0.0.1:{port}/proxy")
        started = time.monotonic()
        client.open(str(rrd))
        view = None
        while time.monotonic() - started < SETTLE_SECONDS:
            if view is None:
                views = [v for v in client.get_state().views if v.name.startswith("return per episode")]
                view = views[0].view_id if views else None
            t = time.monotonic() - started
            png = work / f"shot_{len(shots):03d}.png"
            try:
                client.save_screenshot(str(png), view_id=view)
            except ConnectionError:   # the recording's own blueprint replaced the first one
                view = None
                continue
            if png.exists():
                shots.append((t, curve_pixels(png) if view is not None else 0, png))
            if len(shots) > 5 and view is not None and len({n for _, n, _ in shots[-5:]}) == 1 \
                    and shots[-1][1] > 0:
                break   # unchanged over the last five shots: settled
        client.quit(wait=False)
    finally:
        if viewer.poll() is None:
            viewer.terminate()
            viewer.wait(10)
    final = shots[-1][1]
    drawn = next(i for i, (_, n, _) in enumerate(shots) if n >= 0.95 * final)
    if keep is not None:
        for name, i in (("first", 0), ("drawn", drawn), ("settled", len(shots) - 1)):
            (keep / f"{label}_{name}.png").write_bytes(shots[i][2].read_bytes())
    return {"curve_drawn_s": round(shots[drawn][0], 2), "shots": len(shots),
            "curve_pixels_first_shot": shots[0][1], "curve_pixels_settled": final,
            "first_shot_s": round(shots[0][0], 2)}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("bag", type=Path, nargs="?", default=None,
                        help="the bag to replay (default: the newest .mcap under bags/)")
    parser.add_argument("--runs", type=int, default=2)
    parser.add_argument("--keep", type=Path, default=None, help="write the grabs as PNGs here")
    parser.add_argument("--json", type=Path, default=REPO / "bench" / "out" / "replay_load.json",
                        help="where to write the figures (bench/run_all.py passes its own)")
    args = parser.parse_args()
    if args.bag is None:
        bags = sorted((REPO / "bags").rglob("*.mcap"), key=lambda p: p.stat().st_mtime)
        if not bags:
            parser.error("no bag given and none under bags/: run `make demo` first, or pass BAG.mcap")
        args.bag = bags[-1]
        print(f"replaying the newest bag under bags/: {args.bag}", flush=True)
    args.json.parent.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix="rsrl-bench-replay-"))
    written, compacted = work / "replay.rrd", work / "replay.optimized.rrd"
    t0 = time.monotonic()
    subprocess.run([sys.executable, "-m", "rsrl_bringup.cli", "replay", str(args.bag), "-o", str(written)],
                   check=True, stdout=subprocess.DEVNULL)
    replay_s = time.monotonic() - t0
    env = quiet_viewer_environment(work / "cli")
    with open(compacted, "wb") as f:
        subprocess.run([rerun_binary(), "rrd", "optimize", str(written)], check=True, stdout=f,
                       stderr=subprocess.DEVNULL, env=env)
    if args.keep is not None:
        args.keep.mkdir(parents=True, exist_ok=True)
    results = {"bag": str(args.bag), "replay_s": round(replay_s, 1), "runs": []}
    for run in range(args.runs):
        for label, rrd in (("as_written", written), ("optimized", compacted)):
            r = load_time(rrd, args.keep if run == 0 else None, label)
            r.update(label=label, run=run + 1, mib=round(rrd.stat().st_size / 2**20, 1))
            results["runs"].append(r)
            print(f"run {run + 1} {label:10s} {r['mib']:5.1f} MiB: learning curve drawn {r['curve_drawn_s']} s "
                  f"after open (pixels drawn: {r['curve_pixels_first_shot']} in the first shot at "
                  f"{r['first_shot_s']} s, {r['curve_pixels_settled']} settled; {r['shots']} shots)", flush=True)
    args.json.write_text(json.dumps(results, indent=2))
    print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
