"""Start a node, spin it, and stop it cleanly on Ctrl-C (SIGINT) or SIGTERM.

rclpy's own signal handler shuts the context down before our code runs, so a node could no
longer log its final summary. We take SIGINT/SIGTERM ourselves: the handler only records the
request (an exception raised from it could land inside rclpy's C++ calls, e.g. while a message
is taken, and surface there as a RuntimeError), the spin loop sees it within SPIN_TIMEOUT seconds,
the node gets `on_shutdown()` while its context is still valid, then the executor, the node and
rclpy are shut down in that order; the exit code is 0 (a node that stops itself with
SystemExit(code) exits with that code). The handler is installed even if SIGINT was inherited as
ignored (a background job of a non-interactive shell), as rclpy's own would be.
"""
from __future__ import annotations

import signal

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions

SPIN_TIMEOUT = 0.2  # s


_stop_requested = False


def _request_stop(signum, frame):
    global _stop_requested
    _stop_requested = True


def run(node_factory, args=None) -> int:
    global _stop_requested
    _stop_requested = False
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    signal.signal(signal.SIGINT, _request_stop)
    signal.signal(signal.SIGTERM, _request_stop)
    node = None
    executor = None
    code = 0
    try:
        node = node_factory()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        while rclpy.ok() and not _stop_requested:
            executor.spin_once(timeout_sec=SPIN_TIMEOUT)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except SystemExit as stop:  # a node refusing its start-up parameters
        code = stop.code if isinstance(stop.code, int) else 2
        if not isinstance(stop.code, int):
            print(f"error: {stop.code}", flush=True)
    finally:
        signal.signal(signal.SIGINT, signal.SIG_IGN)  # a second Ctrl-C must not cut the cleanup
        if node is not None:
            shutdown = getattr(node, "on_shutdown", None)
            if shutdown is not None:
                shutdown()
        # Teardown in order, each before what it uses: the executor (its guard conditions live
        # in the context), the node (its DDS entities), then the context. Leaving the executor
        # to the garbage collector at interpreter exit can destroy its guard conditions after
        # the context is gone.
        if executor is not None:
            executor.shutdown()
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code
