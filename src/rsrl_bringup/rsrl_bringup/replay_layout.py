"""The Rerun blueprint of a replay: drawings and step plots on the left, the learning curve and
the risk tabs on the right."""
from __future__ import annotations

from typing import Dict, Sequence

from . import drawing

MAX_SYSTEM_VIEWS = 4  # one drawing per environment, up to this many (all are recorded)
RENDER_FPS = {"CartPole": 50, "Acrobot": 15}  # gymnasium's metadata["render_fps"]


def _whole_run(rrb, timelines: Sequence[str]):
    return [rrb.VisibleTimeRange(t, start=rrb.TimeRangeBoundary.infinite(),
                                 end=rrb.TimeRangeBoundary.infinite()) for t in timelines]


def blueprint(rrb, env_ids: Sequence[int], kind: str, max_length: float, have: Dict[str, object],
              timeline: str = "frame"):
    """The layout: drawings and step plots on the left, learning curve and risk on the right.

    Every view names the entities it shows explicitly (Rerun's queries support only a trailing
    ``/**`` wildcard; ``/plots/*/reward`` would match nothing).
    """
    if kind == "CartPole":
        (x0, x1), y = drawing.cartpole_extent(max_length)
    else:
        (x0, x1), y = drawing.acrobot_extent(max_length)
    shown = list(env_ids)[:MAX_SYSTEM_VIEWS]
    left = []
    if have["system"]:
        left += [rrb.Spatial2DView(name=f"{kind} env {e}", origin=f"/system/env_{e}",
                                   visual_bounds=rrb.VisualBounds2D(x_range=[x0, x1],
                                                                    y_range=list(drawing.view_range(y))))
                 for e in shown]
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
            top = 2.1 if kind == "Acrobot" else 1.1
            plots.append(rrb.TimeSeriesView(
                name="action (CartPole 0 left, 1 right)" if kind == "CartPole" else "action (0 -1, 1 0, 2 +1)",
                origin="/plots", contents=[f"/plots/env_{e}/action" for e in env_ids],
                time_ranges=recent, axis_y=rrb.ScalarAxis(range=(-0.1, top)),
                plot_legend=rrb.PlotLegend(visible=len(env_ids) > 1)))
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
        tabs.append(rrb.Spatial2DView(name="mean / CVaR vs pole length", origin="/risk/chart"))
    if "/risk/distribution" in have["risk"]:
        tabs.append(rrb.Spatial2DView(name="return distribution per pole length",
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
