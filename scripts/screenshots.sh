#!/usr/bin/env bash
# Regenerate the README's Rerun screenshots (docs/rerun_*.png) from a real run:
#   1. `rsrl watch --save` listens to a `rsrl demo` run (train, then the evaluator's sweep) and
#      records what the live view shows;
#   2. `rsrl replay` turns the demo's bag into the replay recording (once per risk tab shown);
#   3. each recording is opened in the real Rerun viewer under a virtual display (Xvfb, Mesa's
#      software Vulkan) and its window saved as PNG, scaled to 1600 px wide and palette-quantised
#      (each < 500 KB).
# usage: scripts/screenshots.sh [TRAIN_EPISODES [EVAL_EPISODES]]   (default 300 30; ~5 min)
#        scripts/screenshots.sh --reshoot    (steps 2 and 3 again, from the last run's bag and live view)
# The recordings stay in bags/screenshots/ (git-ignored). Each is compacted (`rerun rrd optimize`)
# before it is shot: the viewer loads a recording of thousands of small chunks (what a live
# stream is made of) progressively and would take its shot with some views still empty.
# Needs: make setup; Debian packages xvfb mesa-vulkan-drivers libvulkan1.
set -euo pipefail
cd "$(dirname "$0")/.."
reshoot=false
if [ "${1:-}" = "--reshoot" ]; then reshoot=true; shift; fi
train=${1:-300}; evals=${2:-30}
bash scripts/setup.sh >/dev/null  # the installed `rsrl` must be the current source (seconds if it is)
set +u  # colcon's setup.bash reads unset variables
# shellcheck disable=SC1091
source env.sh
set -u
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST ROS_DOMAIN_ID=${ROS_DOMAIN_ID_SCREENSHOTS:-${ROS_DOMAIN_ID:-46}}
command -v Xvfb >/dev/null && [ -e /usr/share/vulkan/icd.d/lvp_icd.x86_64.json ] || {
  echo "screenshots: needs Xvfb and Mesa's Vulkan driver: apt-get install xvfb mesa-vulkan-drivers libvulkan1" >&2; exit 1; }
work=bags/screenshots
mkdir -p docs "$work"

if ! $reshoot; then
echo "[screenshots] rsrl watch + rsrl demo --train-episodes $train --eval-episodes $evals (domain $ROS_DOMAIN_ID)"
rsrl watch --save "$work/live.rrd" --stats >"$work/watch.log" 2>&1 & watch=$!
sleep 4
before=$(ls -t bags/rsrl_*.mcap 2>/dev/null | head -1 || true)
rsrl demo --train-episodes "$train" --eval-episodes "$evals" >"$work/demo.log" 2>&1 || { tail -20 "$work/demo.log"; exit 1; }
kill -TERM "$watch"; wait "$watch" || true
tail -1 "$work/watch.log"
bag=$(ls -t bags/rsrl_*.mcap | head -1)
[ "$bag" != "$before" ] || { echo "screenshots: the demo wrote no new bag" >&2; exit 1; }
echo "$bag" >"$work/bag.txt"
fi
bag=$(cat "$work/bag.txt")
echo "[screenshots] bag $bag"
rsrl replay "$bag" -o "$work/replay.rrd" | tail -1
rsrl replay "$bag" -o "$work/replay_distribution.rrd" --risk-tab distribution | tail -1

viewer=$(python -c 'import os, rerun_cli; print(os.path.join(os.path.dirname(rerun_cli.__file__), "rerun"))')
# The viewer and the rerun CLI run with a config of their own: usage analytics, the update check
# (api.github.com) and the welcome screen's download off, so nothing leaves this machine
# (rsrl_bringup.viewer; tests/test_confinement.py checks it with a packet capture).
quiet=$(mktemp -d)
trap 'rm -rf "$quiet"' EXIT
eval "$(python -c '
import shlex, sys
from pathlib import Path
from rsrl_bringup.viewer import quiet_viewer_environment
env = quiet_viewer_environment(Path(sys.argv[1]))
for name in ("XDG_CONFIG_HOME", "XDG_DATA_HOME", "XDG_RUNTIME_DIR"):
    print(f"export {name}={shlex.quote(env[name])}")
' "$quiet")"
shoot() {  # shoot RECORDING OUT.png
  local disp=$(( 300 + RANDOM % 300 )) xpid
  "$viewer" rrd optimize "$1" -o "$work/compact.rrd" >/dev/null 2>&1
  # The pointer of a fresh X server sits at the screen's centre; a screen twice the window's
  # height keeps it below the window, so no hover tooltip covers a view.
  Xvfb ":$disp" -screen 0 1600x2200x24 -nolisten tcp >/dev/null 2>&1 & xpid=$!
  sleep 1
  DISPLAY=":$disp" WGPU_BACKEND=vulkan \
    timeout 120 "$viewer" -j 1 --window-size 1600x1000 --screenshot-to "$work/raw.png" "$work/compact.rrd" >/dev/null 2>&1 || true
  kill "$xpid" 2>/dev/null || true
  [ -s "$work/raw.png" ] || { echo "screenshots: the viewer wrote no screenshot of $1" >&2; exit 1; }
  python - "$work/raw.png" "$2" <<'EOF'
import sys
from PIL import Image
img = Image.open(sys.argv[1]).convert("RGB")
if img.width > 1600:
    img = img.resize((1600, round(img.height * 1600 / img.width)), Image.LANCZOS)
img.quantize(colors=256, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE).save(sys.argv[2], optimize=True)
EOF
  rm -f "$work/raw.png"
  echo "[screenshots] $2 ($(( $(stat -c %s "$2") / 1024 )) KiB)"
}
shoot "$work/replay.rrd" docs/rerun_replay.png
shoot "$work/replay_distribution.rrd" docs/rerun_replay_distribution.png
shoot "$work/live.rrd" docs/rerun_watch.png
