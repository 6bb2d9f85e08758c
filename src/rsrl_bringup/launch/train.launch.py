"""ROS 2 launch file of the training graph (`make setup` installs `ros2 launch`; see the README):

    ros2 launch rsrl_bringup train.launch.py env:=CartPole algorithm:=r_ac beta:=-0.001 episodes:=1000   # R-AC reaches the cap after ~550 episodes (docs/r_ac.md)
    ros2 launch rsrl_bringup train.launch.py one_process:=true   # env and agent nodes in one process

The nodes and their parameters come from rsrl_bringup.launch_graph.train_graph(), the same
description `rsrl launch train` uses. The launch ends when the agent exits after its episodes.
A node that exits with an error code while the graph runs (e.g. the agent refusing
`algorithm:=foo`) ends the launch with exit code 1 and a line naming the node and its code
(launch has no way to hand the node's own code on: an error raised in an event handler is how
`ros2 launch` exits non-zero).
"""
import functools

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, OpaqueFunction, RegisterEventHandler
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from rsrl_bringup.launch_graph import ONE_PROCESS_KEY, agent_key, in_one_process, ros_value, train_graph

ARGUMENTS = {
    "env": ("CartPole", "CartPole or Acrobot"),
    "algorithm": ("r_reinforce", "r_reinforce | reinforce_baseline | r_ac"),
    "beta": ("0.0", "risk parameter (0 = risk-neutral)"),
    "episodes": ("500", "training episodes; the launch ends after them"),
    "seed": ("0", "seed of the env and the agent"),
    "max_episode_steps": ("200", "episode cap (paper: 200)"),
    "eval": ("false", "also start the evaluator node"),
    "checkpoint_dir": ("", "agent checkpoint directory (empty: none)"),
    "tensorboard_dir": ("", "the agent's TensorBoard curves (empty: none)"),
    "namespace": ("", "namespace of the whole graph, e.g. /run1"),
    "one_process": ("false", "run the env and agent nodes in one process (rsrl_bringup env_agent)"),
}


def _nodes(context):
    value = {name: LaunchConfiguration(name).perform(context) for name in ARGUMENTS}
    graph = train_graph(env=value["env"], algorithm=value["algorithm"], beta=float(value["beta"]),
                        episodes=int(value["episodes"]), seed=int(value["seed"]),
                        max_episode_steps=int(value["max_episode_steps"]),
                        evaluate=value["eval"].lower() in ("1", "true", "yes"),
                        checkpoint_dir=value["checkpoint_dir"], tensorboard_dir=value["tensorboard_dir"])
    if value["one_process"].lower() in ("1", "true", "yes"):
        graph = in_one_process(graph)
    actions = []
    for spec in graph:
        if spec.key == ONE_PROCESS_KEY:   # two nodes in one process: each keeps its name, and gets its
            # parameters as -p NODE:name:=value (a parameters file would give them to every node)
            node = Node(package=spec.package, executable=spec.executable, namespace=value["namespace"],
                        ros_arguments=[a for name, v in spec.parameters.items() for a in ("-p", f"{name}:={ros_value(v)}")],
                        output="screen")
        else:
            node = Node(package=spec.package, executable=spec.executable, name=spec.name,
                        namespace=value["namespace"], parameters=[spec.parameters], output="screen")
        actions.append(node)
        actions.append(RegisterEventHandler(OnProcessExit(
            target_action=node, on_exit=functools.partial(_on_exit, ends_launch=spec.key == agent_key(graph)))))
    return actions


class NodeFailed(RuntimeError):
    """A node exited with an error: `ros2 launch` logs this one line and exits 1."""


def _on_exit(event, context, ends_launch):
    if event.returncode != 0 and not context.is_shutdown:
        raise NodeFailed(f"{event.process_name} exited with code {event.returncode}; "
                         "stopping the graph")
    if ends_launch:
        return [EmitEvent(event=Shutdown(reason="agent finished"))]
    return None


def generate_launch_description():
    return LaunchDescription(
        [DeclareLaunchArgument(name, default_value=default, description=text)
         for name, (default, text) in ARGUMENTS.items()]
        + [OpaqueFunction(function=_nodes)])
