"""`rsrl watch`: a live Rerun view of a running graph (a node that only listens).

::

    rsrl watch                         # spawns the native viewer, watches the graph in /
    rsrl watch --namespace /run1       # the graph started with --ros-args -r __ns:=/run1
    rsrl watch --connect rerun+http://127.0.0.1:9876/proxy   # a viewer that is already running
    rsrl watch --save live.rrd         # no viewer: record what it would show (headless)
    rsrl watch --web                   # no display: serve the web viewer on 127.0.0.1:9090

The viewer it starts (native, or ``--web``) listens on 127.0.0.1 only (``--bind`` to change
that): rsrl_bringup.viewer. Without a display (no DISPLAY / WAYLAND_DISPLAY) it refuses the
native viewer at once, naming the alternatives, with exit code 2.

It subscribes, relative to its namespace, to ``env/step`` (the system and the step plots),
``agent/episode`` (the learning curve) and ``eval/risk_report`` (the evaluator's risk table),
and logs them to Rerun as the replay does (rsrl_bringup.replay_rerun, replay_risk), on the
timelines ``wall_time``, ``episode`` and ``step``.

It does not slow the loop it watches: its EnvStep subscription is best effort with a queue
of one (the env node publishes without waiting for it), and the node does not spin
continuously: ``max_rate`` times a second it takes what is waiting (the newest step; DDS has
overwritten the older ones in the queue of one, in its own threads, without waking Python),
draws it and sleeps. Every step in between is dropped (the counts: ``--stats``). A Python
callback per step would cost the 2 shared cores more than the loop can spare (a first version
that spun continuously ran the loop at 0.57 x). Rerun's SDK sends from a background thread;
``memory_limit`` bounds what a spawned viewer holds.
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path
from typing import Dict, List

import numpy as np

from . import drawing, replay_layout, replay_rerun, replay_risk

APPLICATION_ID = "rsrl_watch"


# ----------------------------------------------------------------------------- the view (no rclpy)
class LiveView:
    """Turns EnvStep / EpisodeSummary / RiskReport fields into Rerun logs.

    ``offer_step`` keeps only the newest EnvStep; ``draw`` logs it (once) and is called at the
    drawing rate; every EnvStep that was replaced before it was drawn counts as dropped.
    """

    def __init__(self, rec, rr, rrb):
        self.rec, self.rr, self.rrb = rec, rr, rrb
        self.pending = None  # (EnvStep fields, receive time)
        self.received = self.drawn = self.dropped = 0
        self.skipped = 0  # steps of an episode between two that arrived (overwritten in DDS)
        self.last_keys: Dict[int, tuple] = {}
        self.kind = ""
        self.env_ids: List[int] = []
        self.returns_so_far: Dict[int, float] = {}
        self.curve_entities: List[str] = []
        self.max_length = 0.5
        self.reports = 0
        self.parameter = ""  # the swept parameter (the latest RiskReport's), "" until one came
        self.unit = ""

    # --- input (cheap: called from the subscription callbacks)
    def offer_step(self, fields: dict, now_ns: int) -> None:
        self.received += 1
        if self.pending is not None:
            self.dropped += 1
        for e, episode, step in zip(fields["env_id"], fields["episode"], fields["step"]):
            last = self.last_keys.get(int(e))
            if last is not None and last[0] == int(episode) and int(step) > last[1] + 1:
                self.skipped += int(step) - last[1] - 1  # never reached us: DDS kept the newer one
            self.last_keys[int(e)] = (int(episode), int(step))
        self.pending = (fields, now_ns)

    # --- output
    def draw(self) -> bool:
        """Log the newest EnvStep if there is one not drawn yet."""
        if self.pending is None:
            return False
        msg, now_ns = self.pending
        self.pending = None
        rr = self.rr
        kind = msg["frame_id"] or {4: "CartPole", 6: "Acrobot"}.get(int(msg["observation_size"]), "")
        env_ids = [int(e) for e in msg["env_id"]]
        lengths = [float(v) for v in msg["pole_length"]]
        finite = [v for v in lengths if not math.isnan(v)]
        if kind != self.kind or sorted(set(env_ids) | set(self.env_ids)) != self.env_ids \
                or max(finite, default=0.0) > self.max_length:
            self.kind = kind if kind in replay_rerun.DRAWN_KINDS else "CartPole"
            self.env_ids = sorted(set(env_ids) | set(self.env_ids))
            self.max_length = max([self.max_length] + finite)
            for e in self.env_ids:
                replay_rerun.log_static_scene(self.rec, rr, e, self.kind)
            self.send_layout()
        d = int(msg["observation_size"])
        obs = np.asarray(msg["observation"], dtype=np.float64).reshape(len(env_ids), d)
        names = list(msg.get("parameter_names") or [])
        values = list(msg.get("parameter_values") or [])
        table = (np.asarray(values, np.float64).reshape(len(env_ids), len(names))
                 if names and len(values) == len(names) * len(env_ids) else None)
        parameter = self._parameter(names, lengths)
        for i, e in enumerate(env_ids):
            step, episode = int(msg["step"][i]), int(msg["episode"][i])
            self.returns_so_far[e] = (0.0 if step == 0 else self.returns_so_far.get(e, 0.0)) \
                + float(msg["reward"][i])
            self.rec.set_time("wall_time", timestamp=np.datetime64(now_ns, "ns"))
            self.rec.set_time("episode", sequence=episode)
            self.rec.set_time("step", sequence=step)
            rows = replay_rerun.StepRows(
                env_id=e, kind=self.kind, episodes=np.array([episode]), steps=np.array([step]),
                frames=np.array([self.drawn]), log_times_ns=np.array([now_ns]),
                observations=obs[i:i + 1], rewards=np.array([float(msg["reward"][i])]),
                returns_so_far=np.array([self.returns_so_far[e]]), actions=np.array([math.nan]),
                pole_lengths=np.array([lengths[i]]),
                captions=[f"episode {episode} · step {step} · " + replay_rerun.parameter_caption(
                    self.kind, parameter, self._value(parameter[0], names, table, i, lengths[i])) + " · live"])
            self._log_state(rows, now_ns)
        self.drawn += 1
        return True

    def _parameter(self, names: List[str], lengths: List[float]) -> tuple:
        """(name, unit) the caption names: the latest RiskReport's parameter, else the pole
        length if the env has one, else the kind's first parameter (EnvStep.parameter_names)."""
        if self.parameter:
            return self.parameter, self.unit
        if any(not math.isnan(v) for v in lengths) or not names:
            return replay_risk.POLE_LENGTH, "m"
        return names[0], replay_risk.parameter_unit(self.kind, names[0])

    @staticmethod
    def _value(name: str, names: List[str], table, i: int, length: float) -> float:
        if table is not None and name in names:
            return float(table[i, names.index(name)])
        return length if name == replay_risk.POLE_LENGTH else math.nan

    def _log_state(self, rows: replay_rerun.StepRows, now_ns: int = 0) -> None:
        rr, rec = self.rr, self.rec
        root = f"/system/env_{rows.env_id}"
        if rows.kind not in ("CartPole", "Acrobot"):  # Pendulum, MuJoCo: the replay's drawing
            replay_rerun.log_system(rec, rr, rows, times=[
                rr.TimeColumn("wall_time", timestamp=np.array([now_ns], dtype="datetime64[ns]")),
                rr.TimeColumn("episode", sequence=rows.episodes), rr.TimeColumn("step", sequence=rows.steps)])
        elif rows.kind == "CartPole":
            x, theta = drawing.cartpole_state(rows.observations)
            centre, pivot, tip = drawing.cartpole_points(x, theta, rows.pole_lengths)
            half = drawing.CART_WIDTH / 2 - drawing.CART_HEIGHT / 2
            rec.log(f"{root}/cart", rr.LineStrips2D(drawing.to_view(
                np.stack([centre - [half, 0.0], centre + [half, 0.0]], axis=1))))
            rec.log(f"{root}/pole", rr.LineStrips2D(drawing.to_view(np.stack([pivot, tip], axis=1))))
            rec.log(f"{root}/axle", rr.Points2D(drawing.to_view(pivot)))
        else:
            t1, t2 = drawing.acrobot_angles(rows.observations)
            base, elbow, tip = drawing.acrobot_points(t1, t2, rows.pole_lengths)
            rec.log(f"{root}/links", rr.LineStrips2D(drawing.to_view(np.stack([base, elbow, tip], axis=1))))
            rec.log(f"{root}/joints", rr.Points2D(drawing.to_view(np.concatenate([base, elbow]))))
        if rows.kind in ("CartPole", "Acrobot"):
            rec.log(f"{root}/caption", rr.Points2D([replay_rerun.caption_position(rows.kind)], labels=rows.captions))
        leaf, _, values = replay_rerun.state_signal(rows)
        rec.log(f"/plots/env_{rows.env_id}/{leaf}", rr.Scalars(float(values[0])))
        rec.log(f"/plots/env_{rows.env_id}/return", rr.Scalars(float(rows.returns_so_far[0])))

    def episode(self, fields: dict, now_ns: int) -> None:
        """One learning-curve point per finished episode (series per mode and pole length)."""
        mode = str(fields["mode"]) or "unknown"
        names = list(fields.get("parameter_names") or [])
        values = list(fields.get("parameter_values") or [])
        name, unit = self._parameter(names, [float(fields.get("pole_length", math.nan))])
        value = (float(values[names.index(name)]) if name in names and len(values) == len(names)
                 else float(fields.get("pole_length", math.nan)))
        (leaf, legend), = replay_rerun.length_groups([value], (name, unit)).values()
        entity = f"/returns/{mode}/{leaf}"
        if entity not in self.curve_entities:
            self.curve_entities.append(entity)
            self.rec.log(entity, self.rr.SeriesPoints(
                names=[f"{mode} {legend}"], markers=["circle" if mode == "eval" else "diamond"],
                marker_sizes=[2.5], colors=[replay_rerun.length_colour(self._colour_fraction(name, value))
                                            if mode == "eval" else replay_rerun.TRAIN_COLOUR]), static=True)
            self.send_layout()
        self.rec.reset_time()  # no step timeline left over from the last drawing
        self.rec.set_time("wall_time", timestamp=np.datetime64(now_ns, "ns"))
        self.rec.set_time("episode", sequence=int(fields["episode"]))
        self.rec.log(entity, self.rr.Scalars(float(fields["episode_return"])))

    def _colour_fraction(self, name: str, value: float) -> float:
        """Where a value sits on the colour ramp: the pole length from 0.2 m (blue) to 0.8 m
        (red), as before; another parameter from half (blue) to twice (red) its nominal value."""
        if math.isnan(value):
            return 0.5
        if name == replay_risk.POLE_LENGTH:
            return (value - 0.2) / 0.6
        from rsrl_common.env_spec import ALL_ENV_SPECS

        spec = ALL_ENV_SPECS.get(self.kind)
        nominal = spec.nominal_parameters().get(name) if spec is not None else None
        if not nominal or value <= 0:
            return 0.5
        return 0.5 + math.log2(value / nominal) / 2

    def risk_report(self, fields: dict) -> None:
        """The evaluator's latest RiskReport as the risk table."""
        self.reports += 1
        from rsrl_eval_node.bag_reader import BagContents

        table = replay_risk.risk_table(BagContents(path="live", risk_reports=[fields]))
        self.parameter, self.unit = table.parameter, table.unit
        table.check = f"live: report {self.reports} received from the evaluator"
        self.rec.log("/risk/table", self.rr.TextDocument(
            replay_risk.risk_markdown(table, {}, {}, live=True), media_type=self.rr.MediaType.MARKDOWN), static=True)
        if self.reports == 1:
            self.send_layout()

    def _curve_name(self) -> str:
        if not self.parameter or self.parameter == replay_risk.POLE_LENGTH:
            return "return per episode: train ◆ grey, eval ● blue 0.2 m → red 0.8 m"
        return (f"return per episode: train ◆ grey, eval ● by {self.parameter}, blue half → red twice "
                "its nominal value")

    def send_layout(self) -> None:
        rrb = self.rrb
        if not self.env_ids:
            return
        leaf, state_name = replay_rerun.STATE_SIGNALS.get(self.kind, replay_rerun.STATE_SIGNALS["CartPole"])
        recent = [rrb.VisibleTimeRange("wall_time", start=rrb.TimeRangeBoundary.cursor_relative(seconds=-20.0),
                                       end=rrb.TimeRangeBoundary.cursor_relative(seconds=0.5))]
        left = [replay_layout.system_view(rrb, self.kind, e, self.max_length, " (live)")
                for e in self.env_ids[:replay_layout.MAX_SYSTEM_VIEWS]]
        left.append(rrb.Horizontal(
            rrb.TimeSeriesView(name=state_name, origin="/plots", time_ranges=recent,
                               contents=[f"/plots/env_{e}/{leaf}" for e in self.env_ids],
                               plot_legend=rrb.PlotLegend(visible=len(self.env_ids) > 1)),
            rrb.TimeSeriesView(name="return so far", origin="/plots", time_ranges=recent,
                               contents=[f"/plots/env_{e}/return" for e in self.env_ids],
                               plot_legend=rrb.PlotLegend(visible=len(self.env_ids) > 1))))
        right = []
        if self.curve_entities:
            right.append(rrb.TimeSeriesView(
                name=self._curve_name(), origin="/returns",
                contents=list(self.curve_entities),
                time_ranges=[rrb.VisibleTimeRange(t, start=rrb.TimeRangeBoundary.infinite(),
                                                  end=rrb.TimeRangeBoundary.infinite())
                             for t in ("wall_time", "episode", "step")],
                axis_x=rrb.TimeAxis(view_range=rrb.TimeRange(start=rrb.TimeRangeBoundary.infinite(),
                                                             end=rrb.TimeRangeBoundary.infinite())),
                plot_legend=rrb.PlotLegend(visible=False)))
        if self.reports:
            right.append(rrb.TextDocumentView(name="risk table (evaluator, live)", origin="/risk/table"))
        main = rrb.Horizontal(rrb.Vertical(*left, row_shares=[2] * (len(left) - 1) + [1]),
                              *([rrb.Vertical(*right)] if right else []),
                              column_shares=[1, 1] if right else None)
        self.rec.send_blueprint(rrb.Blueprint(
            # following: the viewer stays on the newest data as it arrives
            main, rrb.TimePanel(timeline="wall_time", state="collapsed", play_state="following"),
            rrb.BlueprintPanel(state="collapsed"), rrb.SelectionPanel(state="collapsed")))


# ----------------------------------------------------------------------------- the node
def make_node(view: LiveView, max_rate: float):
    from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor
    from rclpy.node import Node
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

    from rsrl_common.topics import ENV_STEP, EPISODE_SUMMARY, RISK_REPORT
    from rsrl_eval_node.bag_writer import to_plain
    from rsrl_msgs.msg import EnvStep, EpisodeSummary, RiskReport

    # best effort, one deep: the env node never waits for this reader, and a slow viewer
    # makes DDS drop steps here instead of queueing them
    LATEST_ONLY = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT,
                             history=HistoryPolicy.KEEP_LAST)
    EVERY = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)

    class WatchNode(Node):
        def __init__(self):
            super().__init__("rsrl_watch")
            self.declare_parameter("max_rate", float(max_rate), ParameterDescriptor(
                description="Drawings per second at most (newer steps replace older ones; the "
                            "rest are dropped and counted).",
                floating_point_range=[FloatingPointRange(from_value=1.0, to_value=240.0)],
                read_only=True))
            self.view = view
            self.create_subscription(EnvStep, ENV_STEP, self.on_step, LATEST_ONLY)
            self.create_subscription(EpisodeSummary, EPISODE_SUMMARY, self.on_episode, EVERY)
            self.create_subscription(RiskReport, RISK_REPORT, self.on_report, 10)
            self.callbacks = 0  # the polling loop (spin_at_rate) takes messages until none is left
            self.get_logger().info(
                f"watching {self.resolve_topic_name(ENV_STEP)}, {self.resolve_topic_name(EPISODE_SUMMARY)}, "
                f"{self.resolve_topic_name(RISK_REPORT)}; drawing at most "
                f"{self.get_parameter('max_rate').value:g} per second")

        def on_step(self, msg):
            self.callbacks += 1
            self.view.offer_step({"frame_id": msg.header.frame_id, "env_id": list(msg.env_id),
                                  "episode": list(msg.episode), "step": list(msg.step),
                                  "observation_size": msg.observation_size,
                                  "observation": msg.observation.tolist(),
                                  "reward": msg.reward.tolist(), "pole_length": msg.pole_length.tolist(),
                                  "parameter_names": list(msg.parameter_names),
                                  "parameter_values": msg.parameter_values.tolist()},
                                 time.time_ns())

        def on_episode(self, msg):
            self.callbacks += 1
            self.view.episode(to_plain(msg), time.time_ns())

        def on_report(self, msg):
            self.callbacks += 1
            self.view.risk_report(to_plain(msg))

        def on_shutdown(self):
            self.view.draw()

    return WatchNode()


def spin_at_rate(node, view: LiveView, rate: float, ros_args, viewer_gone=lambda: None) -> int:
    """Poll the subscriptions ``rate`` times a second (see the module docstring); SIGTERM and
    Ctrl-C end it, and so does viewer_gone() returning a reason (the viewer it started has
    exited). Returns the exit code."""
    import signal

    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    def stop(signum, frame):
        raise KeyboardInterrupt

    rclpy.init(args=ros_args, signal_handler_options=SignalHandlerOptions.NO)
    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)  # also when started with SIGINT ignored (a background job)
    watcher = None
    try:
        watcher = node()
        executor = SingleThreadedExecutor()
        executor.add_node(watcher)
        period = 1.0 / rate
        while rclpy.ok():
            start = time.monotonic()
            reason = viewer_gone()
            if reason is not None:
                print(f"rsrl watch: {reason}; stopping", file=sys.stderr)
                break
            while True:  # everything waiting now: one step at most, summaries, reports
                before = watcher.callbacks
                executor.spin_once(timeout_sec=0.0)
                if watcher.callbacks == before:
                    break
            view.draw()
            time.sleep(max(0.0, period - (time.monotonic() - start)))
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        if watcher is not None:
            watcher.on_shutdown()
            watcher.destroy_node()
        rclpy.try_shutdown()
    return 0


# ----------------------------------------------------------------------------- command line
def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--namespace", default="",
                        help="namespace of the graph to watch (as in --ros-args -r __ns:=/run1)")
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--connect", metavar="URL",
                       help="stream to a running viewer (e.g. rerun+http://127.0.0.1:9876/proxy)")
    where.add_argument("--save", type=Path, metavar="FILE.rrd",
                       help="no viewer: write what it would show to this .rrd file")
    where.add_argument("--web", action="store_true",
                       help="serve the web viewer (no display needed) until Ctrl-C")
    parser.add_argument("--port", type=int, default=9876,
                        help="gRPC port of the viewer it starts (default 9876)")
    parser.add_argument("--web-port", type=int, default=9090, help="HTTP port of the web viewer")
    parser.add_argument("--bind", default="127.0.0.1",
                        help="address the viewer it starts listens on (0.0.0.0: every interface)")
    parser.add_argument("--max-rate", type=float, default=15.0,
                        help="drawings per second at most (default 15)")
    parser.add_argument("--stats", action="store_true", help="print received/drawn/dropped on exit")


NO_DISPLAY = ("rsrl watch: error: no display (DISPLAY / WAYLAND_DISPLAY unset) for the native "
              "viewer; use --save FILE.rrd (record, open later), --connect URL (a viewer running "
              "elsewhere) or --web (a web viewer on 127.0.0.1:9090)")
VIEWER_START_TIMEOUT = 10.0  # s; a viewer here listens after ~0.5 s, 2-3 s on a busy machine


def _error(text: str) -> int:
    print(f"rsrl watch: error: {text}", file=sys.stderr)
    return 2


def _check_connect_url(url: str) -> str | None:
    """None if something listens where `url` points, else why not (checked before anything
    starts: the SDK would otherwise retry in the background and fail only at exit)."""
    from urllib.parse import urlparse

    from .viewer import listening

    parsed = urlparse(url)
    if parsed.scheme not in ("rerun", "rerun+http", "rerun+https") or not parsed.hostname:
        return f"--connect {url!r}: expected a URL such as rerun+http://127.0.0.1:9876/proxy"
    port = parsed.port or (443 if parsed.scheme == "rerun+https" else 9876)
    if not listening(parsed.hostname, port):
        return f"--connect {url}: no viewer listens on {parsed.hostname}:{port}"
    return None


class StartedViewer:
    """A viewer process started by `rsrl watch` (native or web), its output kept in a file."""

    def __init__(self, args):
        import subprocess
        import tempfile

        from .viewer import viewer_command

        self.web = bool(args.web)
        self.log = tempfile.TemporaryFile()
        self.host = "127.0.0.1" if args.bind in ("0.0.0.0", "::", "") else args.bind
        self.port = args.port
        self.url = f"rerun+http://{self.host}:{args.port}/proxy"
        self.proc = subprocess.Popen(
            viewer_command(args.port, bind=args.bind, web_port=args.web_port if args.web else None),
            stdin=subprocess.DEVNULL, stdout=self.log, stderr=subprocess.STDOUT, start_new_session=True)

    def failure(self, timeout: float) -> str | None:
        from .viewer import wait_until_listening

        reason = wait_until_listening(self.proc, self.host, self.port, timeout)
        if reason is None:
            return None
        self.stop()
        return f"{reason}: {self.last_line()}"

    def last_line(self) -> str:
        self.log.seek(0)
        lines = [line.strip() for line in self.log.read().decode(errors="replace").splitlines() if line.strip()]
        return lines[-1][-300:] if lines else "(no output)"

    def gone(self) -> str | None:
        return None if self.proc.poll() is None else f"the viewer exited (code {self.proc.returncode})"

    def stop(self) -> None:
        """Stop it (the web viewer at exit; a failed native one), by its process group."""
        import os
        import signal
        import subprocess

        if self.proc.poll() is None:
            try:
                os.killpg(self.proc.pid, signal.SIGTERM)
                self.proc.wait(timeout=3)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait()
            except ProcessLookupError:
                pass
        self.proc.poll()  # reaped: no defunct `rerun` left behind


def main(args: argparse.Namespace) -> int:
    if not 1.0 <= args.max_rate <= 240.0:
        return _error(f"--max-rate must be in [1, 240], got {args.max_rate:g}")
    if args.save is not None and (args.save.suffix != ".rrd" or not args.save.parent.is_dir()):
        return _error(f"--save needs an .rrd file in an existing directory, got {str(args.save)!r}")
    spawn = args.save is None and not args.connect
    if spawn and not args.web:
        from .viewer import has_display

        if not has_display():
            print(NO_DISPLAY, file=sys.stderr)
            return 2
    if args.connect:
        reason = _check_connect_url(args.connect)
        if reason is not None:
            return _error(reason)
    import rerun as rr
    import rerun.blueprint as rrb

    started = None
    if spawn:
        started = StartedViewer(args)
        reason = started.failure(VIEWER_START_TIMEOUT)
        if reason is not None:
            return _error(reason + ("" if args.web else "; without a working display use --save, --connect or --web"))
        if args.web:
            print(f"rsrl watch: web viewer on http://{started.host}:{args.web_port}/?url=rerun%2Bhttp%3A%2F%2F"
                  f"{started.host}%3A{args.port}%2Fproxy (Ctrl-C stops it)", flush=True)
    rec = rr.RecordingStream(APPLICATION_ID)
    if args.save is not None:
        rec.save(str(args.save))
    else:
        rec.connect_grpc(args.connect or started.url)
    rec.send_recording_name(f"rsrl watch {args.namespace or '/'}")
    view = LiveView(rec, rr, rrb)
    ros_args = ["--ros-args", "-r", f"__ns:={args.namespace}"] if args.namespace else None
    code = spin_at_rate(lambda: make_node(view, args.max_rate), view, args.max_rate, ros_args,
                        viewer_gone=started.gone if started is not None else lambda: None)
    try:  # bounded: a viewer that went away must not hold the exit (the SDK would wait for it)
        rec.flush(timeout_sec=2.0)
        rec.disconnect()
    except Exception as error:  # the SDK raises RuntimeError once its gRPC sink gave up
        print(f"rsrl watch: the viewer did not take the last data ({error})", file=sys.stderr)
    if started is not None and started.web:
        started.stop()
    if args.stats or args.save is not None:
        print(f"rsrl watch: {view.received} steps received, {view.drawn} drawn, {view.dropped} "
              f"dropped here, at least {view.skipped} skipped in DDS (newer ones came first); {len(view.curve_entities)} return series, "
              f"{view.reports} risk report(s)" + (f"; wrote {args.save}" if args.save else ""))
    return code
