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

# --- 0. a full ROS 2 Jazzy already sourced? ---------------------------------------------
# With /opt/ros/jazzy (or another Jazzy prefix) sourced before setup, that installation provides
# rclpy, ros2, launch and composition_interfaces: the venv then sees its Python packages
# (--system-site-packages) and gets no ros-jazzy-* wheels and no source-built command line.
SYSTEM_ROS=""
if [ "${ROS_DISTRO:-}" = "jazzy" ]; then
    IFS=: read -r -a _prefixes <<< "${AMENT_PREFIX_PATH:-}"
    for _p in "${_prefixes[@]}"; do
        if [ -x "$_p/bin/ros2" ] && [ -f "$_p/setup.bash" ]; then SYSTEM_ROS="$_p"; break; fi
    done
fi
if [ -n "$SYSTEM_ROS" ]; then
    say "using the sourced ROS 2 Jazzy at $SYSTEM_ROS (its rclpy, ros2 and launch) instead of the PyPI wheels"
    echo "$SYSTEM_ROS" > "$STAMPS/system_ros"
else
    rm -f "$STAMPS/system_ros"
fi

# --- 1. virtual environment -------------------------------------------------------------
if [ ! -x "$VENV/bin/python" ]; then
    say "creating $VENV with $("$PYTHON_BIN" --version)"
    if [ -n "$SYSTEM_ROS" ]; then
        "$PYTHON_BIN" -m venv --system-site-packages "$VENV"
    else
        "$PYTHON_BIN" -m venv "$VENV"
    fi
fi

# --- 2. pinned packages -----------------------------------------------------------------
# setuptools < 80: `colcon build` of ament_python packages breaks with >= 80 (colcon-core#696).
req_hash="$(hash_of "$REPO/requirements.txt" "$REPO/requirements.lock")${SYSTEM_ROS:+-system:$SYSTEM_ROS}"
if ! stamp_ok packages "$req_hash"; then
    say "installing pinned packages (first time: ~6 GB, torch pulls its CUDA wheels; a few minutes)"
    "$VENV/bin/python" -m pip install --quiet --disable-pip-version-check 'pip>=24' 'setuptools==79.0.1' wheel
    requirements="$REPO/requirements.txt"
    if [ -n "$SYSTEM_ROS" ]; then   # ROS itself comes from the sourced installation
        requirements="$STAMPS/requirements-without-ros-wheels.txt"
        grep -v '^ros-jazzy-' "$REPO/requirements.txt" > "$requirements"
    fi
    "$VENV/bin/python" -m pip install --quiet --disable-pip-version-check \
        -r "$requirements" -c "$REPO/requirements.lock"
    echo "$req_hash" > "$STAMPS/packages"
else
    say "packages up to date"
fi

# --- 3. the ros2 command line ----------------------------------------------------------
# ros2cli (verbs run/node/param/topic/service/interface/pkg), rosidl_runtime_py, launch and
# launch_ros (the `ros2 launch` verb) are pure Python and have no wheels: they are pip-installed
# from their Jazzy releases, pinned here by tag; composition_interfaces (which launch_ros imports)
# is built by colcon in stage 5 from the rcl_interfaces release. Their PyPI dependencies
# (argcomplete, osrf-pycommon, lark-parser, ...) are in requirements.txt. Where the sources come from:
#   RSRL_ROS_SOURCES=<dir>   a directory of the releases as tarballs <name>-<tag>.tar.gz
#   (unset)                  ../shared/vendor beside the repo if it holds them, else
#   RSRL_ROS_SOURCES=git     the upstream git repositories at the tags below.
# Sources are unpacked into ros_ws/upstream/ (ignored by git). No source: one line, and go on.
UPSTREAM_GIT="https://github.com/ros2"
UPSTREAM=(  # name tag python-packages-inside (. = the repository root)
    "ros2cli 0.32.2 ros2cli ros2run ros2node ros2param ros2topic ros2service ros2interface ros2pkg"
    "rosidl_runtime_py 0.13.1 ."
    "launch 3.4.3 launch launch_xml launch_yaml"
    "launch_ros 0.26.6 launch_ros ros2launch"
    "rcl_interfaces 2.0.2"   # only composition_interfaces, built by colcon
)
UPSTREAM_DIR="$REPO/ros_ws/upstream"
COMPOSITION_INTERFACES=""     # its source folder, once available (stage 5 builds it)

ros_cli_installed() {  # every pinned Python package importable metadata-wise at its tag
    "$VENV/bin/python" - "${UPSTREAM[@]}" <<'PY'
import sys
from importlib import metadata
for line in sys.argv[1:]:
    name, tag, *packages = line.split()
    for package in packages:
        try:
            if metadata.version(name if package == "." else package) != tag:
                sys.exit(1)
        except metadata.PackageNotFoundError:
            sys.exit(1)
PY
}

ros_sources=""
if [ -n "$SYSTEM_ROS" ]; then
    say "ros2 command line: from $SYSTEM_ROS"
elif [ "${RSRL_ROS_SOURCES:-}" = "git" ]; then
    ros_sources="git"
elif [ -n "${RSRL_ROS_SOURCES:-}" ]; then
    ros_sources="$(cd "$RSRL_ROS_SOURCES" 2>/dev/null && pwd || echo "$RSRL_ROS_SOURCES")"
elif [ -f "$REPO/../shared/vendor/ros2cli-0.32.2.tar.gz" ]; then
    ros_sources="$(cd "$REPO/../shared/vendor" && pwd)"
else
    ros_sources="git"
fi

if [ -n "$ros_sources" ]; then
    missing=()
    if [ "$ros_sources" != "git" ]; then
        for entry in "${UPSTREAM[@]}"; do
            read -r name tag _ <<< "$entry"
            [ -f "$ros_sources/$name-$tag.tar.gz" ] || missing+=("$name-$tag.tar.gz")
        done
    elif ! timeout 20 git ls-remote --exit-code --tags "$UPSTREAM_GIT/ros2cli" 0.32.2 >/dev/null 2>&1; then
        missing+=("$UPSTREAM_GIT (not reachable)")
    fi
    if [ "${#missing[@]}" -gt 0 ]; then
        say "no ros2 command line: no source in $ros_sources (missing ${missing[*]}); set RSRL_ROS_SOURCES=<dir of tarballs>; the nodes still run by path"
        ros_sources=""
    fi
fi

if [ -n "$ros_sources" ]; then
    ros_hash="$(printf '%s\n' "${UPSTREAM[@]}" "$ros_sources" | sha256sum | cut -d' ' -f1)-$req_hash"
    mkdir -p "$UPSTREAM_DIR"
    # Unpack (or clone) each release once; a tag's folder is never changed afterwards.
    for entry in "${UPSTREAM[@]}"; do
        read -r name tag _ <<< "$entry"
        target="$UPSTREAM_DIR/$name-$tag"
        [ -d "$target" ] && continue
        if [ "$ros_sources" = "git" ]; then
            git clone --quiet --depth 1 --branch "$tag" "$UPSTREAM_GIT/$name" "$target.partial"
        else
            mkdir -p "$target.partial"
            tar -xzf "$ros_sources/$name-$tag.tar.gz" -C "$target.partial" --strip-components=1
        fi
        mv "$target.partial" "$target"
    done
    if stamp_ok ros_cli "$ros_hash" && [ -x "$VENV/bin/ros2" ] && ros_cli_installed; then
        say "ros2 command line up to date"
    elif [ -x "$VENV/bin/ros2" ] && ros_cli_installed; then
        say "ros2 command line already in the venv at the pinned tags"
        echo "$ros_hash" > "$STAMPS/ros_cli"
    else
        say "installing the ros2 command line (ros2cli 0.32.2, launch 3.4.3, launch_ros 0.26.6) from $ros_sources"
        targets=()
        for entry in "${UPSTREAM[@]}"; do
            read -r name tag packages <<< "$entry"
            for package in $packages; do
                targets+=("$UPSTREAM_DIR/$name-$tag/$package")
            done
        done
        # --no-deps: their setup.py files name ROS packages (rclpy, ament_index_python, ...) that
        # the wheels provide under other distribution names; the PyPI ones are in requirements.txt.
        "$VENV/bin/python" -m pip install --quiet --disable-pip-version-check --no-deps \
            --no-build-isolation "${targets[@]}" > "$STAMPS/ros_cli_install.log" 2>&1 \
            || { tail -n 30 "$STAMPS/ros_cli_install.log"; echo "[setup] installing the ros2 command line failed; full log: .setup-stamps/ros_cli_install.log" >&2; exit 1; }
        ros_cli_installed || { echo "[setup] the ros2 command line did not install" >&2; exit 1; }
        echo "$ros_hash" > "$STAMPS/ros_cli"
    fi
fi

# composition_interfaces is built with the workspace whenever its source was unpacked.
if [ -z "$SYSTEM_ROS" ] && [ -d "$UPSTREAM_DIR/rcl_interfaces-2.0.2/composition_interfaces" ]; then
    COMPOSITION_INTERFACES="$UPSTREAM_DIR/rcl_interfaces-2.0.2/composition_interfaces"
fi

# --- 4. CMake exports of the ROS wheels -------------------------------------------------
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

# --- 5. colcon build of the workspace ---------------------------------------------------
# Inputs: every file of the packages (msgs/ and src/), plus the installed packages, plus
# composition_interfaces when the ros2 command line is installed from source.
src_hash="$(cd "$REPO" && find msgs src -type f -not -path '*/__pycache__/*' -print0 | sort -z \
    | xargs -0 sha256sum | sha256sum | cut -d' ' -f1)-$req_hash-${COMPOSITION_INTERFACES:+composition_interfaces}"
base_paths=(../msgs ../src)
[ -n "$COMPOSITION_INTERFACES" ] && base_paths+=("$COMPOSITION_INTERFACES")
if ! stamp_ok build "$src_hash" || [ ! -f "$REPO/ros_ws/install/setup.bash" ]; then
    say "colcon build in ros_ws/ (msgs/, src/${COMPOSITION_INTERFACES:+ and composition_interfaces})"
    (
        mkdir -p "$REPO/ros_ws" && cd "$REPO/ros_ws"
        export PATH="$VENV/bin:$PATH" VIRTUAL_ENV="$VENV"
        export AMENT_PREFIX_PATH="$VENV${SYSTEM_ROS:+:$AMENT_PREFIX_PATH}"
        export CMAKE_PREFIX_PATH="$VENV${SYSTEM_ROS:+:${CMAKE_PREFIX_PATH:-}}"
        export LD_LIBRARY_PATH="$VENV/lib:${LD_LIBRARY_PATH:-}" _ROS_WHEELS_BOOTSTRAP_COMPLETE=1
        export PYTHONWARNINGS="ignore::DeprecationWarning"
        "$VENV/bin/colcon" --log-base log build --base-paths "${base_paths[@]}" \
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
