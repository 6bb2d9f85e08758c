"""Start a node, spin it, and stop it cleanly on Ctrl-C (SIGINT) or SIGTERM.

rclpy's own signal handler shuts the context down before our code runs, so a node could no
longer log its final summary. We take SIGINT/SIGTERM ourselves: the handler only records the
request (an exception raised from it could land inside rclpy's C++ calls, e.g. while a message
is taken, and surface there as a RuntimeError), the spin loop sees it within SPIN_TIMEOUT seconds,
the node gets `on_shutdown()` while its context is still valid, then the executor, the node and
rclpy are shut down in that order; the exit code is 0 (a node that stops itself -- request_exit(code)
from a callback, SystemExit(code) while starting -- exits with that code). The handler is installed even if SIGINT was inherited as
ignored (a background job of a non-interactive shell), as rclpy's own would be. run_together()
does the same for several nodes in one process (`ros2 run rsrl_bringup env_agent`).

Every node gets a read-only `executor` parameter: 'events' (rclpy's experimental EventsExecutor,
which is woken per event by the middleware) or 'single' (rclpy's SingleThreadedExecutor, which
rebuilds its wait set of every entity at each spin); the default is the environment variable
RSRL_EXECUTOR, else 'events' (bench/bench_ros_loop.py measures both; the test suite passes
under either).
"""
from __future__ import annotations

import os
import signal

import rclpy
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions

from .parameters import check_choice, declare, describe

SPIN_TIMEOUT = 0.2  # s
EXECUTORS = ("single", "events")


_stop_requested = False
_exit_code = None   # set by request_exit()


def _request_stop(signum, frame):
    global _stop_requested
    _stop_requested = True


def request_exit(code: int = 0) -> None:
    """Stop the node from inside a callback: the spin loop ends once the callback returns, the node
    gets on_shutdown(), and the process exits with `code`. Raising SystemExit in a callback would
    end the process too, but the EventsExecutor logs an exception that reaches it as FATAL, with a
    traceback, before passing it on -- in every run that finishes normally."""
    global _stop_requested, _exit_code
    _exit_code = int(code)
    _stop_requested = True


def make_executor(kind: str, context=None) -> Executor:
    """The executor named by an `executor` parameter value ('single' or 'events')."""
    if kind == "events":
        from rclpy.experimental import EventsExecutor
        return EventsExecutor(context=context)
    return SingleThreadedExecutor(context=context)


def declare_executor_parameter(node) -> str:
    default = os.environ.get("RSRL_EXECUTOR", "events")
    if default not in EXECUTORS:
        raise SystemExit(f"RSRL_EXECUTOR must be one of {list(EXECUTORS)}, got {default!r}")
    return declare(node, "executor", default, describe(
        "Which rclpy executor spins this node: 'events' (the experimental EventsExecutor, faster "
        "per message) or 'single' (SingleThreadedExecutor). Default: $RSRL_EXECUTOR, else "
        "'events'. Fixed while the node runs (read-only).", read_only=True, choices=EXECUTORS),
        check=check_choice(EXECUTORS))


def run(node_factory, args=None) -> int:
    """Spin the node node_factory() makes until Ctrl-C, SIGTERM or request_exit(); its exit code."""
    return run_together([node_factory], args)


def run_together(node_factories, args=None) -> int:
    """Several nodes in one process, spun by one executor (made in this order, shut down in the
    reverse order). In a lockstep loop, a message between two nodes of one process is handed
    over inside the process and no process waits for another to wake up (bench_ros_loop.py)."""
    global _stop_requested, _exit_code
    _stop_requested, _exit_code = False, None
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    signal.signal(signal.SIGINT, _request_stop)
    signal.signal(signal.SIGTERM, _request_stop)
    nodes: list = []
    executor = None
    code = 0
    try:
        for factory in node_factories:
            nodes.append(factory())
        executor = make_executor(_one_executor_kind(nodes))
        for node in nodes:
            executor.add_node(node)
        while rclpy.ok() and not _stop_requested:
            executor.spin_once(timeout_sec=SPIN_TIMEOUT)
        if _exit_code is not None:
            code = _exit_code
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except SystemExit as stop:  # a node refusing its start-up parameters
        code = stop.code if isinstance(stop.code, int) else 2
        if not isinstance(stop.code, int):
            print(f"error: {stop.code}", flush=True)
    finally:
        signal.signal(signal.SIGINT, signal.SIG_IGN)  # a second Ctrl-C must not cut the cleanup
        for node in reversed(nodes):
            shutdown = getattr(node, "on_shutdown", None)
            if shutdown is not None:
                shutdown()
        # Teardown in order, each before what it uses: the executor (its guard conditions live
        # in the context), the nodes (their DDS entities), then the context. Leaving the executor
        # to the garbage collector at interpreter exit can destroy its guard conditions after
        # the context is gone.
        if executor is not None:
            executor.shutdown()
        for node in reversed(nodes):
            node.destroy_node()
        rclpy.try_shutdown()
    return code


def _one_executor_kind(nodes) -> str:
    kinds = {node.get_name(): declare_executor_parameter(node) for node in nodes}
    if len(set(kinds.values())) > 1:
        raise SystemExit(f"nodes of one process share one executor, but their `executor` parameters "
                         f"differ: {kinds}")
    return next(iter(kinds.values()))
