"""`rsrl`: the command line of the project.

Each subcommand lives in its own module of rsrl_bringup with two functions,
`add_arguments(parser)` and `main(args) -> int`; a module is imported only when its subcommand
runs, so `rsrl --help` stays fast (torch is not imported for it).
"""
from __future__ import annotations

import argparse
import importlib
import sys

# subcommand -> (module, one-line help)
COMMANDS = {
    "launch": ("rsrl_bringup.launch_graph",
               "start the node graph (env, agent, evaluator) as `ros2 run` would, stop it on Ctrl-C"),
    "demo": ("rsrl_bringup.demo",
             "train over ROS topics (CartPole or --env Acrobot), evaluate the frozen policy at perturbed pole lengths, print the risk table"),
    "sweep": ("rsrl_research.sweep",
              "reproduce the paper in-process: seeds x betas x learning rates x pole lengths"),
    "evaluate": ("rsrl_bringup.evaluate",
                 "the evaluator's pole-length sweep of a checkpoint, in-process: the ROS sweep's episodes"),
    "compare": ("rsrl_research.agent_compare",
                "rsrl agents vs Stable-Baselines3 agents: same env steps and seeds, one evaluator sweep, one report"),
    "replay": ("rsrl_bringup.replay", "replay an MCAP bag in Rerun"),
    "watch": ("rsrl_bringup.watch", "watch a running graph live in Rerun (drops frames, never blocks it)"),
}


class DefaultsHelpFormatter(argparse.HelpFormatter):
    """Help lines end with "(default: X)" where an option has a real default that its help
    text does not already state (None, False and [] mean "not given" and are not shown)."""

    def _get_help_string(self, action):
        text = action.help or ""
        default = action.default
        if (action.option_strings and "default" not in text and default is not argparse.SUPPRESS
                and default is not None and default is not False and default != [] and default != ""):
            shown = " ".join(map(str, default)) if isinstance(default, list | tuple) else default
            text += f" (default: {shown})"
        return text


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    parser = argparse.ArgumentParser(
        prog="rsrl", description="Risk-sensitive RL with exponential criteria, on ROS 2.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (_, text) in COMMANDS.items():
        sub.add_parser(name, help=text, add_help=False)
    if not argv or argv[0] not in COMMANDS:
        parser.parse_args(argv)  # prints help / the error for an unknown command
        parser.print_help()
        return 2
    name = argv[0]
    module = importlib.import_module(COMMANDS[name][0])
    command_parser = argparse.ArgumentParser(prog=f"rsrl {name}", description=COMMANDS[name][1],
                                             formatter_class=DefaultsHelpFormatter)
    module.add_arguments(command_parser)
    args = command_parser.parse_args(argv[1:])
    try:
        return int(module.main(args) or 0)
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
