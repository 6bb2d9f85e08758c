"""`ros2 run rsrl_bringup env_agent`: the env node and the agent node in one process, one executor.

The same two nodes as `ros2 run rsrl_env_node env_node` + `ros2 run rsrl_agent_node agent_node`,
with the same names, topics, parameters and services (`ros2 param set /rsrl_env pole_length 0.8`
works as before), but spun together. A lockstep round trip then stays inside the process: neither
node waits for the other process to be woken up, which is most of a round trip between two
processes here (bench/bench_ros_loop.py measures both layouts).

Parameters: `-p name:=value` sets the parameter on both nodes, as for any process (useful for
`seed`, `env`, `executor`); `-p rsrl_env:name:=value` and `-p rsrl_agent:name:=value` set it on
one node, also under a namespace (rcl alone matches such a rule only when the node has none);
`--params-file` works as usual. Both nodes must agree on `executor`: they share one.

    ros2 run rsrl_bringup env_agent --ros-args -p rsrl_agent:mode:=eval -p rsrl_env:num_envs:=8
"""
from __future__ import annotations

import re
import sys
from typing import Dict, List, Tuple

import yaml

from rsrl_bringup.launch_graph import NODE_PARAMETER_RULE

NODE_NAMES = ("rsrl_env", "rsrl_agent")   # the nodes' default names (EnvNode, AgentNode)
# Parameters both nodes have, with different meanings: a rule for both would be refused by one.
DIFFERENT_MEANINGS = {"mode": "lockstep | realtime on rsrl_env, train | eval on rsrl_agent"}
_FOR_BOTH = re.compile(r"([A-Za-z_][\w.]*):=(.*)", re.S)


def split_targeted(argv: List[str]) -> Tuple[List[str], Dict[str, dict]]:
    """Take the `-p NODE:name:=value` rules for NODE in NODE_NAMES out of the ROS arguments.

    Returns the remaining argv (for rclpy.init) and {node name: {parameter: value}}, the value
    read as YAML as rcl reads it. Other rules, and everything outside --ros-args, stay as given.
    Raises ValueError for a value that is not YAML, and for a rule for both nodes of a name that
    means different things on each (DIFFERENT_MEANINGS).
    """
    rest: List[str] = []
    targeted: Dict[str, dict] = {name: {} for name in NODE_NAMES}
    in_ros_args = False
    i = 0
    while i < len(argv):
        arg = argv[i]
        if arg == "--ros-args":
            in_ros_args = True
        elif arg == "--":
            in_ros_args = False
        elif in_ros_args and arg in ("-p", "--param") and i + 1 < len(argv):
            match = NODE_PARAMETER_RULE.fullmatch(argv[i + 1])
            both = _FOR_BOTH.fullmatch(argv[i + 1])
            if both and both.group(1) in DIFFERENT_MEANINGS:
                name = both.group(1)
                raise ValueError(f"-p {argv[i + 1]}: `{name}` is a parameter of both nodes "
                                 f"({DIFFERENT_MEANINGS[name]}): give it to one, as "
                                 f"-p rsrl_env:{name}:=... or -p rsrl_agent:{name}:=...")
            if match and match.group(1) in NODE_NAMES:
                node, name, text = match.groups()
                try:
                    targeted[node][name] = yaml.safe_load(text)
                except yaml.YAMLError:
                    raise ValueError(f"-p {argv[i + 1]}: {text!r} is not a YAML value "
                                     "(ROS reads parameter values as YAML)") from None
                i += 2
                continue
        rest.append(arg)
        i += 1
    return rest, targeted


def main(args=None) -> None:
    from rclpy.parameter import Parameter

    from rsrl_agent_node.node import AgentNode
    from rsrl_common.spin import run_together
    from rsrl_env_node.node import EnvNode

    try:
        argv, targeted = split_targeted(list(sys.argv if args is None else args))
    except ValueError as error:   # the one-line refusal of a node refusing a start-up value
        print(f"error: {error}", flush=True)
        raise SystemExit(2) from None

    def overrides(node_name):
        return [Parameter(name, value=value) for name, value in targeted[node_name].items()]

    # The env first: its first step is out before the agent subscribes, and a lockstep env
    # re-sends an unanswered step (resend_period), as it does when the agent starts later.
    raise SystemExit(run_together(
        [lambda: EnvNode(parameter_overrides=overrides("rsrl_env")),
         lambda: AgentNode(parameter_overrides=overrides("rsrl_agent"))], argv))


if __name__ == "__main__":
    main()
