"""`rsrl demo` (`make demo`): the main job, end to end over ROS topics.

1. starts env_node (CartPole, or --env Acrobot; lockstep, the paper's 200-step cap), agent_node
   (R-REINFORCE, beta = -0.1, risk-averse) and eval_node as separate processes, as `ros2 run`
   would (--one-process: env and agent in one process, `rsrl_bringup env_agent`);
2. the agent trains for --train-episodes episodes at the nominal pole length (CartPole 0.5 m,
   Acrobot 1.0 m), then freezes its policy (after_training = eval);
3. the demo asks the evaluator for a sweep (its `eval/start_sweep` service): the evaluator sets
   the env's `pole_length` to each test length (CartPole 0.2 ... 0.8 m, Acrobot 0.7 ... 1.3 m)
   through the env's parameter service and waits for --eval-episodes evaluation episodes at each
   length, recording everything to MCAP;

The environment's protocol (test lengths, episode cap, hidden units, learning rate) comes from
its EnvSpec (rsrl_common.env_spec). Bad arguments are refused before any node starts.
4. prints the risk table (mean, CVaR_0.1, CVaR_0.9 per pole length) and the paths of the bag
   and the report, then stops every node.
"""
from __future__ import annotations

import json
import signal
import threading
import time
from pathlib import Path

from rsrl_bringup.launch_graph import ALGORITHMS, Launcher, NodeSpec, apply_overrides, in_one_process
from rsrl_common.env_spec import ENV_KINDS, env_spec

SPIN_TIMEOUT = 0.1  # s: how soon the watcher's spin thread notices close()


def test_lengths(args) -> list[float]:
    """--pole-lengths, or the environment's test lengths."""
    return [float(x) for x in (args.pole_lengths or env_spec(args.env).test_lengths)]


def lr_actor(args) -> float | None:
    """--lr-actor; else the spec's for R-REINFORCE; else None (the agent's per-algorithm default)."""
    if args.lr_actor is not None:
        return float(args.lr_actor)
    return env_spec(args.env).lr_actor if args.algorithm == "r_reinforce" else None


def refusal(args) -> str | None:
    """Why these arguments cannot run (one line), checked before anything starts."""
    import math

    spec = env_spec(args.env)
    for length in test_lengths(args):
        reason = spec.check_length(length)
        if reason is not None:
            return f"--pole-lengths {length:g}: {reason}"
    for name in ("train_episodes", "eval_episodes"):
        if getattr(args, name) < 1:
            return f"--{name.replace('_', '-')} must be >= 1, got {getattr(args, name)}"
    if not math.isfinite(args.beta):
        return f"--beta must be a finite number, got {args.beta}"
    if args.lr_actor is not None and not (math.isfinite(args.lr_actor) and args.lr_actor > 0):
        return f"--lr-actor must be > 0, got {args.lr_actor}"
    return None


def demo_graph(args) -> list[NodeSpec]:
    spec = env_spec(args.env)
    lengths = test_lengths(args)
    lr = lr_actor(args)
    return [
        NodeSpec("env", "rsrl_env_node", "env_node", "rsrl_env", {
            "env": spec.kind, "seed": args.seed, "max_episode_steps": spec.episode_cap, "mode": "lockstep"}),
        NodeSpec("agent", "rsrl_agent_node", "agent_node", "rsrl_agent", {
            "env": spec.kind, "algorithm": args.algorithm, "beta": float(args.beta), "hidden": spec.hidden,
            **({} if lr is None else {"lr_actor": lr}),
            "seed": args.seed, "mode": "train",
            "max_episodes": args.train_episodes, "after_training": "eval",
            "log_every": max(1, args.train_episodes // 12)}),
        NodeSpec("eval", "rsrl_eval_node", "eval_node", "rsrl_eval", {
            "bag_dir": str(Path(args.bag_dir).resolve()), "sweep_pole_lengths": lengths,
            "sweep_episodes": args.eval_episodes, "sweep_seed": args.seed, "exit_when_done": True}),
    ]


class SweepStarter:
    """When the demo asks the evaluator for its sweep: at the first eval-mode episode, and while
    the evaluator refuses, again at a later one, at most `attempts` times.

    Each node's subscription receives an EpisodeSummary on its own, so the demo can see the first
    eval episode before the evaluator does; the evaluator then still believes the agent is
    training and refuses ("the agent is training"). Seen under CPU load; asking again at the
    next eval episode succeeds. A refusal that persists fails the demo instead of hanging it.
    """

    def __init__(self, attempts: int = 10):
        self.attempts = attempts
        self.tries = 0
        self.in_flight = False
        self.started = False
        self.failure: str | None = None

    def should_request(self) -> bool:
        if self.started or self.in_flight or self.failure is not None:
            return False
        self.tries += 1
        self.in_flight = True
        return True

    def answered(self, success: bool, message: str) -> None:
        self.in_flight = False
        if success:
            self.started = True
        elif self.tries >= self.attempts:
            self.failure = f"the evaluator refused the sweep {self.tries} times; last: {message}"

    def unreachable(self) -> None:
        self.in_flight = False
        self.failure = "the evaluator's eval/start_sweep service is not there"


class Watcher:
    """The demo's own rclpy node: follows episode summaries and starts the sweep when training ends."""

    def __init__(self, launcher: Launcher, train_episodes: int, eval_total: int):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from std_srvs.srv import Trigger

        from rsrl_common.topics import EPISODE_SUMMARY, STREAM_QOS
        from rsrl_msgs.msg import EpisodeSummary

        self.launcher, self.train_episodes, self.eval_total = launcher, train_episodes, eval_total
        self.context = rclpy.Context()
        rclpy.init(context=self.context, signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
        self.node = rclpy.create_node("rsrl_demo", context=self.context)
        self.node.create_subscription(EpisodeSummary, EPISODE_SUMMARY, self.on_summary, STREAM_QOS)
        self.start_sweep = self.node.create_client(Trigger, "eval/start_sweep")
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self._spin, name="rsrl_demo_spin", daemon=True)
        self.sweep = SweepStarter()
        self.eval_seen = 0
        self.train_returns: list[float] = []
        self.started = time.monotonic()

    def _spin(self) -> None:
        # Not executor.spin(): rclpy 7.1's Executor.shutdown() does not wait for a spin running in
        # another thread (its wait is skipped once _is_shutdown is set) and destroys the guard
        # condition that spin is waiting on; the node and the context then go while that thread
        # is inside rcl_wait, and the process aborts at exit ("terminate called without an
        # active exception", exit 134). A loop we can stop and join is shut down in order.
        while not self._stop.is_set() and self.context.ok():
            self.executor.spin_once(timeout_sec=SPIN_TIMEOUT)

    def on_summary(self, msg) -> None:
        if msg.mode == "train":
            self.train_returns.append(msg.episode_return)
            return
        self.eval_seen += 1
        if self.sweep.should_request():
            self.request_sweep()
        elif self.eval_seen % 100 == 0:
            self.launcher.say(f"[rsrl] evaluation: {self.eval_seen} episodes recorded, latest at "
                              f"pole length {msg.pole_length:g} m, {self._elapsed()}")

    def request_sweep(self) -> None:
        from std_srvs.srv import Trigger

        if self.sweep.tries == 1:
            recent = self.train_returns[-20:]
            mean = sum(recent) / max(1, len(recent))
            self.launcher.say(f"[rsrl] training done: {len(self.train_returns)} episodes, mean return of "
                              f"the last 20: {mean:.1f}, {self._elapsed()}; starting the pole-length sweep")
        if not self.start_sweep.wait_for_service(timeout_sec=10.0):
            self.sweep.unreachable()
            return
        self.start_sweep.call_async(Trigger.Request()).add_done_callback(self.on_sweep_answer)

    def on_sweep_answer(self, future) -> None:
        response = future.result()
        success, message = (response.success, response.message) if response is not None \
            else (False, "the service call failed")
        self.sweep.answered(success, message)
        if success:
            self.launcher.say(f"[rsrl] sweep: {message}")
        elif self.sweep.failure is None:
            self.launcher.say(f"[rsrl] sweep refused (attempt {self.sweep.tries} of {self.sweep.attempts}): "
                              f"{message}; asking again at the next eval episode")

    def _elapsed(self) -> str:
        return f"{time.monotonic() - self.started:.0f} s elapsed"

    def close(self) -> None:
        """Stop the spin thread and wait for it, then executor, node and context, in that order."""
        import rclpy

        self._stop.set()
        if self.thread.is_alive():
            self.thread.join()
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def print_report(bag_dir: Path, started_at: float, out, nominal_length: float = 0.5) -> int:
    """Find the sweep report the evaluator wrote for this run and print its table."""
    fresh = [p for p in bag_dir.glob("*.json") if p.stat().st_mtime >= started_at]
    sweeps = [p for p in fresh if ".sweep-" in p.name]
    reports = sorted(sweeps or fresh, key=lambda p: p.stat().st_mtime)
    if not reports:
        out(f"[rsrl] no report was written in {bag_dir}")
        return 1
    report_path = reports[-1]
    report = json.loads(report_path.read_text())
    rows = report["rows"]
    out("")
    out(f"Risk of the return per pole length ({report.get('algorithm', '?')}, "
        f"beta {report.get('beta', '?')}; trained at {nominal_length:g} m, evaluated with the frozen policy)")
    out(f"{'pole length [m]':>15} {'episodes':>9} {'mean':>8} {'CVaR_0.1':>9} {'CVaR_0.9':>9}")
    for row in rows:
        cvar = dict(zip(report["alphas"], row["cvar"]))
        out(f"{row['pole_length']:>15.2f} {row['num_episodes']:>9d} {row['mean']:>8.1f} "
            f"{cvar.get(0.1, float('nan')):>9.1f} {cvar.get(0.9, float('nan')):>9.1f}")
    bag = Path(report.get("bag") or report_path.with_suffix(".mcap"))
    out("")
    out(f"bag:    {bag}")
    out(f"report: {report_path} (also {report_path.with_suffix('.csv').name}, "
        f"{report_path.with_suffix('.md').name}; every eval episode of the bag: "
        f"{bag.with_suffix('.json').name})")
    out(f"replay: rsrl replay {bag} -o {bag.with_suffix('.rrd')}   (or: rerun {bag})")
    return 0


def _worth_showing(key: str, line: str) -> bool:
    """On the terminal: the agent's progress, where the bag goes, and anything that went wrong."""
    return ("train episode" in line or "recording to" in line or "sweep: setting" in line or "[WARN]" in line
            or "[ERROR]" in line or "Traceback" in line or "rror" in line)


def add_arguments(parser) -> None:
    parser.add_argument("--env", choices=ENV_KINDS, default="CartPole",
                        help="environment; its test lengths, episode cap, hidden units and learning "
                             "rate come from its spec (rsrl_common.env_spec)")
    parser.add_argument("--train-episodes", type=int, default=300,
                        help="training episodes at the nominal length (CartPole 0.5 m, Acrobot 1.0 m)")
    parser.add_argument("--eval-episodes", type=int, default=100, help="evaluation episodes per pole length")
    parser.add_argument("--pole-lengths", type=float, nargs="+", default=None, metavar="L",
                        help="evaluation pole lengths in metres (CartPole half-length, Acrobot link 1; "
                             "default: CartPole 0.2 ... 0.8, Acrobot 0.7 ... 1.3)")
    parser.add_argument("--algorithm", choices=ALGORITHMS, default="r_reinforce", help="learning algorithm")
    parser.add_argument("--beta", type=float, default=-0.1, help="risk parameter (< 0 risk-averse)")
    parser.add_argument("--lr-actor", type=float, default=None,
                        help="actor learning rate alpha (default: r_reinforce the spec's (0.01), else the "
                             "agent node's default for the algorithm)")
    parser.add_argument("--seed", type=int, default=1, help="seed of the env and the agent")
    parser.add_argument("--bag-dir", default="bags", help="where the evaluator writes the bag and report")
    parser.add_argument("-p", dest="overrides", action="append", default=[], metavar="NODE:name:=value",
                        help="set a parameter of one node (env, agent, eval)")
    parser.add_argument("--one-process", action="store_true",
                        help="run the env and agent nodes in one process (rsrl_bringup env_agent): the same "
                             "nodes, topics and results, a faster lockstep loop")


def main(args) -> int:
    import sys

    reason = refusal(args)
    if reason is not None:
        print(f"rsrl demo: error: {reason}", file=sys.stderr)
        return 2
    bag_dir = Path(args.bag_dir).resolve()
    bag_dir.mkdir(parents=True, exist_ok=True)
    graph = demo_graph(args)
    apply_overrides(graph, args.overrides)
    if args.one_process:
        graph = in_one_process(graph)
    started_at = time.time()
    log_path = bag_dir / f"demo_{time.strftime('%Y%m%d-%H%M%S')}.log"
    launcher = Launcher(graph, episodes=args.train_episodes, echo=_worth_showing, log_path=log_path)
    signal.signal(signal.SIGINT, signal.default_int_handler)
    stopped_by = {}

    def on_sigterm(signum, frame):  # SIGTERM stops the graph exactly like Ctrl-C does
        stopped_by["signal"] = signum
        raise KeyboardInterrupt

    previous_sigterm = signal.signal(signal.SIGTERM, on_sigterm)
    watcher = None
    code = 130
    try:
        launcher.say(f"[rsrl] every node's full log: {log_path}")
        launcher.say(f"[rsrl] demo: train {args.algorithm} (beta {args.beta:g}) on {args.env} for "
                     f"{args.train_episodes} episodes over ROS topics, then evaluate {args.eval_episodes} "
                     f"episodes at each of {len(test_lengths(args))} pole lengths")
        launcher.start()
        watcher = Watcher(launcher, args.train_episodes, args.eval_episodes * len(test_lengths(args)))
        watcher.thread.start()
        code = launcher.wait("eval", give_up=lambda: watcher.sweep.failure)
    except KeyboardInterrupt:
        code = 128 + stopped_by.get("signal", signal.SIGINT)  # 130 Ctrl-C, 143 SIGTERM
        launcher.say("[rsrl] interrupted: stopping every node")
    finally:
        signal.signal(signal.SIGINT, signal.SIG_IGN)  # a second signal must not cut the cleanup
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        launcher.stop()
        if watcher is not None:
            watcher.close()
        signal.signal(signal.SIGTERM, previous_sigterm)
        signal.signal(signal.SIGINT, signal.default_int_handler)
    if code != 0:
        launcher.say(f"[rsrl] demo failed (exit code {code})")
        return code
    return print_report(bag_dir, started_at, launcher.say, env_spec(args.env).nominal_length)
