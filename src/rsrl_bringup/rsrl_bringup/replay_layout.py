"""The Rerun blueprint of a replay: drawings and step plots on the left, the learning curve and
the risk tabs on the right."""
from __future__ import annotations

from typing import Dict, Sequence

from . import drawing
from . import drawing_continuous as dc

MAX_SYSTEM_VIEWS = 4  # one drawing per environment, up to this many (all are recorded)
# gymnasium's metadata["render_fps"] (MuJoCo's: 1 / the task's step)
RENDER_FPS = {"CartPole": 50, "Acrobot": 15, "Pendulum": 30, "InvertedPendulum": 25,
              "InvertedDoublePendulum": 20, "Hopper": 125}
MUJOCO_KINDS = ("InvertedPendulum", "InvertedDoublePendulum", "Hopper")
ACTION_VIEWS = {  # kind: (view name, y range)
    "CartPole": ("action (CartPole 0 left, 1 right)", (-0.1, 1.1)),
    "Acrobot": ("action (0 -1, 1 0, 2 +1)", (-0.1, 2.1)),
    "Pendulum": ("action: torque [N m]", (-2.1, 2.1)),
    "InvertedPendulum": ("action: cart force (x 100 N)", (-3.1, 3.1)),
    "InvertedDoublePendulum": ("action: cart force (x 500 N)", (-1.1, 1.1)),
    "Hopper": ("action: thigh, leg, foot torques (x 200 N m)", (-1.1, 1.1)),
}


def system_view(rrb, kind: str, env_id: int, max_length: float, suffix: str = ""):
    """The drawing of one environment: 2D (y up through drawing.to_view) or, for the MuJoCo
    tasks, 3D (z up)."""
    name, origin = f"{kind} env {env_id}{suffix}", f"/system/env_{env_id}"
    if kind in MUJOCO_KINDS:
        return rrb.Spatial3DView(name=name, origin=origin)
    if kind == "CartPole":
        (x0, x1), y = drawing.cartpole_extent(max_length)
    elif kind == "Pendulum":
        b = dc.pendulum_extent(max_length)
        (x0, x1), y = (-b, b), (-b, b)
    else:
        (x0, x1), y = drawing.acrobot_extent(max_length)
    return rrb.Spatial2DView(name=name, origin=origin, visual_bounds=rrb.VisualBounds2D(
        x_range=[x0, x1], y_range=list(drawing.view_range(y))))


def _whole_run(rrb, timelines: Sequence[str]):
    return [rrb.VisibleTimeRange(t, start=rrb.TimeRangeBoundary.infinite(),
                                 end=rrb.TimeRangeBoundary.infinite()) for t in timelines]


def blueprint(rrb, env_ids: Sequence[int], kind: str, max_length: float, have: Dict[str, object],
              timeline: str = "frame"):
    """The layout: drawings and step plots on the left, learning curve and risk on the right.

    Every view names the entities it shows explicitly (Rerun's queries support only a trailing
    ``/**`` wildcard; ``/plots/*/reward`` would match nothing).
    """
    shown = list(env_ids)[:MAX_SYSTEM_VIEWS]
    left = []
    if have["system"]:
        left += [system_view(rrb, kind, e, max_length) for e in shown]
    # the step plots show the last few episodes up to the cursor
    recent = [rrb.VisibleTimeRange("frame", start=rrb.TimeRangeBoundary.cursor_relative(seq=-600),
                                   end=rrb.TimeRangeBoundary.cursor_relative(seq=60))]
    if have["plots"]:
        leaf, state_name = have["state"]
        plots = [rrb.TimeSeriesView(name=state_name, origin="/plots",
                                    contents=[f"/plots/env_{e}/{leaf}" for e in env_ids],
                                    time_ranges=recent, plot_legend=rrb.PlotLegend(visible=len(env_ids) > 1)),
                 rrb.TimeSeriesView(name="return so far", origin="/plots",
                                    contents=[f"/plots/env_{e}/return" for e in env_ids],
                                    time_ranges=recent, plot_legend=rrb.PlotLegend(visible=len(env_ids) > 1))]
        if have["actions"]:
            name, y_range = ACTION_VIEWS.get(kind, ACTION_VIEWS["CartPole"])
            plots.append(rrb.TimeSeriesView(
                name=name, origin="/plots", contents=[f"/plots/env_{e}/action" for e in env_ids],
                time_ranges=recent, axis_y=rrb.ScalarAxis(range=y_range),
                plot_legend=rrb.PlotLegend(visible=len(env_ids) > 1 or kind == "Hopper")))
        if have["reward"]:
            plots.append(rrb.TimeSeriesView(name="reward", origin="/plots",
                                            contents=[f"/plots/env_{e}/reward" for e in env_ids],
                                            time_ranges=recent))
        left.append(rrb.Horizontal(*plots))
    right = [rrb.TimeSeriesView(name=have.get("curve_name", "return per episode"), origin="/returns",
                                contents=list(have["returns"]),
                                time_ranges=_whole_run(rrb, ("frame", "episode", "bag_time", "step")),
                                axis_x=rrb.TimeAxis(view_range=rrb.TimeRange(
                                    start=rrb.TimeRangeBoundary.infinite(),
                                    end=rrb.TimeRangeBoundary.infinite())),
                                plot_legend=rrb.PlotLegend(visible=False))] if have["returns"] else []
    tabs = [rrb.TextDocumentView(name="risk table (evaluator)", origin="/risk/table")]
    if "/risk/chart" in have["risk"]:
        tabs.append(rrb.Spatial2DView(name=f"mean / CVaR vs {have.get('parameter', 'pole length')}",
                                      origin="/risk/chart"))
    if "/risk/distribution" in have["risk"]:
        tabs.append(rrb.Spatial2DView(name=f"return distribution per {have.get('parameter', 'pole length')}",
                                      origin="/risk/distribution"))
    tabs += [have["metrics"]] if have.get("metrics") is not None else []   # replay_metrics.view()
    tabs.append(rrb.TextDocumentView(name="about this replay", origin="/info"))
    wanted = {"table": "/risk/table", "chart": "/risk/chart", "distribution": "/risk/distribution",
              "metrics": "/metrics"}[have.get("risk_tab", "table")]
    active = next((i for i, v in enumerate(tabs) if str(getattr(v, "origin", "/metrics")) == wanted), 0)
    right.append(rrb.Tabs(*tabs, active_tab=active))
    return rrb.Blueprint(
        rrb.Horizontal(rrb.Vertical(*left, row_shares=[2] * len(left[:-1]) + [1]) if left
                       else rrb.TextDocumentView(origin="/info"),
                       rrb.Vertical(*right, row_shares=[1, 1.2][:len(right)]), column_shares=[1, 1]),
        rrb.TimePanel(timeline=timeline, fps=RENDER_FPS.get(kind, 30), play_state="paused",
                      state="expanded"),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
    )
