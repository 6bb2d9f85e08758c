# Source this file (bash): `source env.sh`. It activates everything rsrl needs:
#   - the virtual environment .venv (ROS 2 Jazzy wheels, torch, gymnasium, mcap, rerun)
#   - the venv as ROS prefix (AMENT_PREFIX_PATH / CMAKE_PREFIX_PATH) and its library path
#   - the colcon workspace overlay ros_ws/install (rsrl_msgs and the node packages)
#   - the `rsrl` command on PATH; `ros2` (in the venv, or from a sourced full ROS 2 Jazzy)
#   - DDS kept on this machine: ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and a ROS_DOMAIN_ID
#     (both only if you have not set them yourself; see docs/distributed.md).
# Run `make setup` first (the test and demo commands do it for you).

if [ -n "${BASH_SOURCE[0]:-}" ]; then
    RSRL_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
else
    RSRL_ROOT="$(pwd)"
fi
export RSRL_ROOT
_rsrl_venv="$RSRL_ROOT/.venv"

if [ ! -x "$_rsrl_venv/bin/python" ] || [ ! -f "$RSRL_ROOT/ros_ws/install/setup.bash" ]; then
    echo "rsrl: not set up yet; run 'make setup' in $RSRL_ROOT first" >&2
    return 1 2>/dev/null || exit 1
fi

# A full ROS 2 Jazzy that setup found sourced (e.g. /opt/ros/jazzy): source it again here.
if [ -f "$RSRL_ROOT/.setup-stamps/system_ros" ] && [ -z "${ROS_DISTRO:-}" ]; then
    # shellcheck disable=SC1090,SC1091
    source "$(cat "$RSRL_ROOT/.setup-stamps/system_ros")/setup.bash"
fi

# Virtual environment (without its prompt change stacking up on repeated sourcing).
export VIRTUAL_ENV="$_rsrl_venv"
case ":$PATH:" in *":$_rsrl_venv/bin:"*) ;; *) export PATH="$_rsrl_venv/bin:$PATH" ;; esac

# The venv root is the ROS prefix of the wheels.
_rsrl_prepend() {  # _rsrl_prepend VAR DIR: put DIR first in VAR unless already there
    local cur="${!1:-}"
    case ":$cur:" in *":$2:"*) ;; *) export "$1=$2${cur:+:$cur}" ;; esac
}
_rsrl_prepend AMENT_PREFIX_PATH "$_rsrl_venv"
_rsrl_prepend CMAKE_PREFIX_PATH "$_rsrl_venv"
# What rclpy's ros_wheels_bootstrapper would otherwise set by re-executing Python once.
for _d in "$_rsrl_venv"/lib/python3.*/site-packages/ros_*.libs; do
    [ -d "$_d" ] && _rsrl_prepend LD_LIBRARY_PATH "$_d"
done
_rsrl_prepend LD_LIBRARY_PATH "$_rsrl_venv/lib"
export _ROS_WHEELS_BOOTSTRAP_COMPLETE=1

# Workspace overlay: prepends ros_ws/install/<pkg> to AMENT_PREFIX_PATH, PYTHONPATH, ...
# shellcheck disable=SC1091
source "$RSRL_ROOT/ros_ws/install/setup.bash"

# The rsrl command line (installed by rsrl_bringup to lib/rsrl_bringup like a ROS executable).
_rsrl_prepend PATH "$RSRL_ROOT/ros_ws/install/rsrl_bringup/lib/rsrl_bringup"

# DDS stays on this machine unless you choose otherwise.
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-42}"
# Node logs line-buffered so progress shows up as it happens.
export PYTHONUNBUFFERED=1
unset _d _rsrl_venv
unset -f _rsrl_prepend
