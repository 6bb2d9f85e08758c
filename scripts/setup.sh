#!/usr/bin/env bash
# One idempotent setup: .venv with pinned packages, usable CMake exports, colcon build of ros_ws/.
# Each stage is skipped when its inputs have not changed since it last succeeded, so a second
# run with nothing changed takes seconds. `make setup` runs this; so do `make test` and `make demo`.
set -euo pipefail

REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="$REPO/.venv"
STAMPS="$REPO/.setup-stamps"
PYTHON_BIN="${PYTHON:-python3}"
mkdir -p "$STAMPS"

say() { printf '[setup] %s\n' "$*"; }
hash_of() { cat "$@" | sha256sum | cut -d' ' -f1; }
stamp_ok() { [ -f "$STAMPS/$1" ] && [ "$(cat "$STAMPS/$1")" = "$2" ]; }

# --- 1. virtual environment -------------------------------------------------------------
if [ ! -x "$VENV/bin/python" ]; then
    say "creating $VENV with $("$PYTHON_BIN" --version)"
    "$PYTHON_BIN" -m venv "$VENV"
fi

# --- 2. pinned packages -----------------------------------------------------------------
# setuptools < 80: `colcon build` of ament_python packages breaks with >= 80 (colcon-core#696).
req_hash="$(hash_of "$REPO/requirements.txt" "$REPO/requirements.lock")"
if ! stamp_ok packages "$req_hash"; then
    say "installing pinned packages (first time: ~6 GB, torch pulls its CUDA wheels; a few minutes)"
    "$VENV/bin/python" -m pip install --quiet --disable-pip-version-check 'pip>=24' 'setuptools==79.0.1' wheel
    "$VENV/bin/python" -m pip install --quiet --disable-pip-version-check \
        -r "$REPO/requirements.txt" -c "$REPO/requirements.lock"
    echo "$req_hash" > "$STAMPS/packages"
else
    say "packages up to date"
fi

# --- 3. CMake exports of the ROS wheels -------------------------------------------------
# The wheels were built in a manylinux container: their exported rosidl_generator_py targets
# name /opt/python/cp311-cp311/... include dirs, which do not exist here, and CMake refuses to
# configure a package that links them. Point them at this venv's Python and numpy headers.
py_include="$("$VENV/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["include"])')"
np_include="$("$VENV/bin/python" -c 'import numpy; print(numpy.get_include())')"
mapfile -t stale < <(grep -l '/opt/python/cp311-cp311' "$VENV"/share/*/cmake/*.cmake 2>/dev/null || true)
if [ "${#stale[@]}" -gt 0 ]; then
    say "repointing ${#stale[@]} CMake export files at $py_include and $np_include"
    sed -i \
        -e "s#/opt/python/cp311-cp311/lib/python3.11/site-packages/numpy/_core/include#$np_include#g" \
        -e "s#/opt/python/cp311-cp311/include/python3.11#$py_include#g" \
        "${stale[@]}"
fi

# --- 4. colcon build of the workspace ---------------------------------------------------
# Inputs: every file of the packages (msgs/ and src/), plus the installed packages.
src_hash="$(cd "$REPO" && find msgs src -type f -not -path '*/__pycache__/*' -print0 | sort -z \
    | xargs -0 sha256sum | sha256sum | cut -d' ' -f1)-$req_hash"
if ! stamp_ok build "$src_hash" || [ ! -f "$REPO/ros_ws/install/setup.bash" ]; then
    say "colcon build in ros_ws/ (msgs/ and src/)"
    (
        mkdir -p "$REPO/ros_ws" && cd "$REPO/ros_ws"
        export PATH="$VENV/bin:$PATH" VIRTUAL_ENV="$VENV"
        export AMENT_PREFIX_PATH="$VENV" CMAKE_PREFIX_PATH="$VENV"
        export LD_LIBRARY_PATH="$VENV/lib:${LD_LIBRARY_PATH:-}" _ROS_WHEELS_BOOTSTRAP_COMPLETE=1
        export PYTHONWARNINGS="ignore::DeprecationWarning"
        "$VENV/bin/colcon" --log-base log build --base-paths ../msgs ../src \
            --build-base build --install-base install \
            --cmake-args -DPython3_EXECUTABLE="$VENV/bin/python" -DBUILD_TESTING=OFF \
            --event-handlers console_cohesion- summary+ status- > "$REPO/ros_ws/last_build.log" 2>&1 \
            || { tail -n 60 "$REPO/ros_ws/last_build.log"; echo "[setup] colcon build failed; full log: ros_ws/last_build.log" >&2; exit 1; }
        tail -n 3 "$REPO/ros_ws/last_build.log"
    )
    echo "$src_hash" > "$STAMPS/build"
else
    say "workspace build up to date"
fi
say "done. Activate with: source env.sh"
