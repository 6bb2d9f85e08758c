"""The agent's training metrics of a bag (rsrl_msgs/AgentMetrics, topic agent/metrics) in `rsrl replay`.

The evaluator records every AgentMetrics message the agent publishes (one per `metrics_every`
updates). This module reads them back and logs them as Rerun time series, one plot per kind:

* ``/metrics/loss/{actor,critic}``, ``/metrics/td_error_abs``, ``/metrics/entropy``,
  ``/metrics/grad_norm/{actor,critic}``, ``/metrics/log_weight/{min,max}``,
  ``/metrics/lr/{actor,critic}``; a series that is NaN throughout (it does not apply to the
  algorithm, e.g. the critic of r_reinforce) is left out;
* on the timelines ``update`` (AgentMetrics.updates), ``episode`` (AgentMetrics.episode, the env's
  episode counter like the rest of the replay), ``bag_time`` and, when the replay draws steps,
  ``frame`` (the last replayed EnvStep recorded before the message, as the learning curve does);
  each series is one chunk (``send_columns``), so a long run loads at once.

view() is the "training metrics" tab of the replay's layout (a grid of these plots over the whole run).
"""
from __future__ import annotations

import struct
from pathlib import Path
from typing import Callable, Dict, List, Optional, Tuple

import numpy as np

SCHEMA = "rsrl_msgs/msg/AgentMetrics"
ORIGIN = "/metrics"
# plot title -> ((entity under /metrics, AgentMetrics field, series name), ...)
PLOTS: Dict[str, Tuple[Tuple[str, str, str], ...]] = {
    "losses": (("loss/actor", "actor_loss", "actor"), ("loss/critic", "critic_loss", "critic")),
    "mean |TD error|": (("td_error_abs", "td_error_abs", "|delta|"),),
    "policy entropy [nats]": (("entropy", "entropy", "entropy"),),
    "gradient norms (before the step)": (("grad_norm/actor", "actor_grad_norm", "actor"),
                                         ("grad_norm/critic", "critic_grad_norm", "critic")),
    "log |w| of the exponential weights": (("log_weight/min", "log_weight_min", "min"),
                                           ("log_weight/max", "log_weight_max", "max")),
    "step sizes": (("lr/actor", "lr_actor", "actor"), ("lr/critic", "lr_critic", "critic")),
}
FIELDS = tuple(field for series in PLOTS.values() for _, field, _ in series)
KEYS = ("updates", "episode", "training_episodes")


def read_metrics(bag: Path) -> Optional[Dict[str, np.ndarray]]:
    """Every AgentMetrics message of the bag as columns (KEYS, FIELDS and ``log_time_ns``), in
    recorded order; None if it has none. A finished bag is read through its index (only the
    metrics channels); one without a summary (writer killed) front to back up to its cut."""
    from mcap.exceptions import McapError
    from mcap.reader import NonSeekingReader, make_reader
    from mcap_ros2.decoder import DecoderFactory

    factory = DecoderFactory()
    decoders: Dict[int, Callable] = {}
    rows: List[Tuple[int, object]] = []

    def take(schema, channel, message) -> None:
        if schema is None or schema.name != SCHEMA:
            return
        if channel.id not in decoders:
            decoder = factory.decoder_for(channel.message_encoding, schema)
            if decoder is None:
                raise ValueError(f"{bag}: no decoder for {SCHEMA} in {channel.message_encoding!r}")
            decoders[channel.id] = decoder
        rows.append((message.log_time, decoders[channel.id](message.data)))

    with open(bag, "rb") as f:
        try:
            summary = make_reader(f).get_summary()
        except (McapError, OSError, ValueError, EOFError, struct.error):   # a cut file: no footer
            summary = None
        f.seek(0)
        if summary is not None:
            topics = [c.topic for c in summary.channels.values()
                      if c.schema_id in summary.schemas and summary.schemas[c.schema_id].name == SCHEMA]
            if not topics:
                return None
            for schema, channel, message in make_reader(f).iter_messages(topics=topics, log_time_order=True):
                take(schema, channel, message)
        else:
            try:
                for schema, channel, message in NonSeekingReader(f).iter_messages():
                    take(schema, channel, message)
            except Exception:  # noqa: BLE001  the cut-off tail (mcap raises several kinds): keep what came before
                pass
    if not rows:
        return None
    out = {"log_time_ns": np.array([t for t, _ in rows], dtype=np.int64)}
    for name in KEYS:
        out[name] = np.array([getattr(m, name) for _, m in rows], dtype=np.int64)
    for name in FIELDS:
        out[name] = np.array([getattr(m, name) for _, m in rows], dtype=np.float64)
    return out


def log_metrics(rec, rr, metrics: Dict[str, np.ndarray], step_times_ns: Optional[np.ndarray] = None
                ) -> Dict[str, List[str]]:
    """Log the series; returns plot title -> its entities (only series with a finite value).
    step_times_ns: the sorted log times of the replayed steps (frame i = the i-th)."""
    times = [rr.TimeColumn("update", sequence=metrics["updates"]),
             rr.TimeColumn("episode", sequence=metrics["episode"]),
             rr.TimeColumn("bag_time", timestamp=metrics["log_time_ns"].astype("datetime64[ns]"))]
    if step_times_ns is not None and len(step_times_ns):
        frames = np.maximum(np.searchsorted(step_times_ns, metrics["log_time_ns"], "right") - 1, 0)
        times.append(rr.TimeColumn("frame", sequence=frames.astype(np.int64)))
    plots: Dict[str, List[str]] = {}
    for title, series in PLOTS.items():
        for leaf, field, name in series:
            values = metrics[field]
            if not np.isfinite(values).any():
                continue   # does not apply to this algorithm
            entity = f"{ORIGIN}/{leaf}"
            rec.log(entity, rr.SeriesLines(names=[name], widths=[1.5]), static=True)
            rec.send_columns(entity, indexes=times, columns=rr.Scalars.columns(scalars=values))
            plots.setdefault(title, []).append(entity)
    return plots


def view(rrb, plots: Dict[str, List[str]], algorithm: str = ""):
    """The "training metrics" tab: one time series view per plot, x = the update count, whole run."""
    whole = [rrb.VisibleTimeRange(t, start=rrb.TimeRangeBoundary.infinite(), end=rrb.TimeRangeBoundary.infinite())
             for t in ("update", "episode", "bag_time", "frame", "step")]
    views = [rrb.TimeSeriesView(name=title, origin=ORIGIN, contents=entities, time_ranges=whole,
                                axis_x=rrb.TimeAxis(view_range=rrb.TimeRange(start=rrb.TimeRangeBoundary.infinite(),
                                                                             end=rrb.TimeRangeBoundary.infinite())),
                                plot_legend=rrb.PlotLegend(visible=len(entities) > 1))
             for title, entities in plots.items()]
    return rrb.Grid(*views, grid_columns=2, name=f"training metrics{f' ({algorithm})' if algorithm else ''}")


def replay(rec, rr, rrb, bag: Path, algorithm: str = "", step_times_ns: Optional[np.ndarray] = None):
    """The hook of `rsrl replay`: log the bag's metrics; returns the tab for the layout (None
    without metrics) and a one-line note."""
    metrics = read_metrics(bag)
    if metrics is None:
        return None, "no training metrics in the bag (agent/metrics: agent_node metrics_every > 0, recorded by the evaluator)"
    plots = log_metrics(rec, rr, metrics, step_times_ns)
    return view(rrb, plots, algorithm), (f"{len(metrics['updates'])} training metrics messages "
                                         f"(updates {metrics['updates'][0]}-{metrics['updates'][-1]})")
