"""`rsrl replay BAG`: turn an rsrl MCAP bag into a Rerun recording with a ready layout.

::

    rsrl replay bags/rsrl_20250101-120000_000000.mcap              # writes ...000000.rrd beside it
    rsrl replay BAG -o run.rrd                                       # headless: just the file
    rsrl replay BAG --spawn                                          # + the native viewer
    rsrl replay BAG --web                                            # + the web viewer, localhost only
    rsrl replay BAG --episode 3 7 --env-id 0 --mode eval --topics /env/step /agent/episode

What the recording holds (entity paths; the blueprint lays them out, every view naming its
entities explicitly: Rerun's queries support only a trailing ``/**`` wildcard):

* ``/system/env_<i>/...``: the system as gymnasium draws it, in metres (rsrl_bringup.drawing),
  y flipped for Rerun's 2D view (y down): CartPole ``track``, ``cart`` (a bar), ``pole`` (2 x
  the recorded half length, from the axle), ``axle``; Acrobot ``goal`` line (above the joint),
  ``links`` (link 1 = the recorded LINK_LENGTH_1, link 2 = 1 m), ``joints``; ``caption`` below
  the track. One row per recorded step.
* ``/plots/env_<i>/pole_angle`` (CartPole, degrees) or ``tip_height`` (Acrobot), ``return``
  (return so far in the episode), ``action`` (no aggregation), ``reward`` (only if it varies).
* ``/returns/<mode>/<pole length>``: the learning curve, one point per episode of the whole
  run, one series per (mode, pole length), on the ``episode``, ``bag_time`` and ``frame``
  timelines.
* ``/risk/table``: the evaluator's last recorded RiskReport (markdown), checked against the
  episodes its rows name (RiskRow.counted_*), with the worst counted episode per length;
  ``/risk/chart`` (mean and CVaR vs pole length) and ``/risk/distribution`` (the return
  histogram per pole length side by side, the CVaR_alpha tail marked): static images
  (rsrl_bringup.replay_charts), so they show on every timeline.
* ``/info``: what was replayed, and what was missing or cut off.

Timelines: ``frame`` (the replayed EnvStep messages in recorded order: play this one),
``step`` (step within the episode: use it with one episode selected), ``episode`` and
``bag_time`` (recording time; the default with ``--episode``, which reads only the summaries
and the chosen episodes' time window through the MCAP index).

A bag whose writer was killed has no MCAP summary: Rerun's own MCAP loader refuses it, but this
command reads it with rsrl_eval_node.bag_reader up to the cut and says so (``--recover`` also
writes a finished copy of the bag that ``rerun BAG`` opens).
"""
from __future__ import annotations

import argparse
import math
import os
import signal
import subprocess
import sys
from pathlib import Path
from typing import Dict, List, Tuple

from . import drawing, viewer
from .replay_episodes import EpisodeTrack, ReplayError, Selection, learning_curve, select, trained_length
from .replay_layout import blueprint
from .replay_rerun import (
    curve_name,
    info_markdown,
    log_plots,
    log_returns,
    log_risk,
    log_static_scene,
    log_system,
    rewards_vary,
    state_signal,
    step_rows,
)
from .replay_risk import RiskTable, risk_markdown, risk_table, worst_episodes

APPLICATION_ID = "rsrl_replay"
RISK_TABS = ("table", "chart", "distribution", "metrics")


# ----------------------------------------------------------------------------- command line
def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("bag", type=Path, help="an rsrl MCAP bag (bags/<run>.mcap)")
    parser.add_argument("-o", "--output", type=Path, default=None,
                        help="the .rrd file to write (default: the bag's name with .rrd); "
                             "alone it only writes the file (headless)")
    parser.add_argument("--spawn", action="store_true",
                        help="open the native Rerun viewer on the recording")
    parser.add_argument("--web", action="store_true",
                        help="serve the Rerun web viewer on 127.0.0.1 until Ctrl-C")
    parser.add_argument("--web-port", type=int, default=9090,
                        help="HTTP port of the web viewer (default 9090; 0 picks a free one)")
    parser.add_argument("--grpc-port", type=int, default=9876,
                        help="gRPC port the viewer serves the recording on (default 9876)")
    parser.add_argument("--episode", type=int, nargs="+", action="extend", metavar="N",
                        help="replay only these episode numbers (EnvStep.episode)")
    parser.add_argument("--env-id", type=int, action="append", metavar="I",
                        help="replay only this environment (repeatable)")
    parser.add_argument("--mode", choices=("train", "eval"), default=None,
                        help="replay only episodes whose EpisodeSummary has this mode")
    parser.add_argument("--topics", nargs="+", metavar="TOPIC",
                        help="read only these bag topics (e.g. /env/step /agent/episode); "
                             "the parts of the layout that need the others are left out")
    parser.add_argument("--risk-tab", choices=RISK_TABS, default="table",
                        help="which tab of the risk panel is open at the start: the evaluator's "
                             "table (default), the mean/CVaR chart, the return distribution or the "
                             "agent's training metrics (replay_metrics)")
    parser.add_argument("--recover", action="store_true",
                        help="for a truncated bag, also write <bag>.recovered.mcap, a finished "
                             "copy that `rerun BAG` can open")


def main(args: argparse.Namespace) -> int:
    try:
        return _run(args)
    except ReplayError as exc:
        print(f"rsrl replay: error: {exc}", file=sys.stderr)
        return 2


def _output_path(args, bag: Path) -> Path:
    out = args.output if args.output is not None else bag.with_suffix(".rrd")
    if out.suffix != ".rrd":
        raise ReplayError(f"the output must be an .rrd file (a Rerun recording), got {str(out)!r}")
    if out.exists() and out.resolve() == bag.resolve():
        raise ReplayError(f"refusing to overwrite the bag {str(bag)!r}")
    if out.is_dir():
        raise ReplayError(f"{str(out)!r} is a directory")
    if not out.parent.is_dir():
        raise ReplayError(f"the output directory {str(out.parent)!r} does not exist")
    return out


def _run(args: argparse.Namespace) -> int:
    bag: Path = args.bag
    out = _output_path(args, bag)
    selection = select(bag, args.episode, args.env_id, args.mode, args.topics)
    table = risk_table(selection.contents)
    curve = learning_curve(selection)  # the whole run, whatever is drawn
    first_frames = {t.key: int(t.frames[0]) for t in selection.drawn if len(t.frames)}
    worst = worst_episodes(selection.contents, table)
    _print_selection(bag, selection)
    notes = _bag_notes(selection.contents, bag, selection.tracks, selection.drawn, args.recover)
    for line in notes:
        print(line)
    return_entities = _write_recording(out, bag, args, selection, table, curve,
                                       risk_markdown(table, worst, first_frames), notes)
    _print_summary(selection, table, return_entities, worst, first_frames)
    print(f"wrote {out} ({out.stat().st_size / 1024:.0f} KiB); open it with: rerun {out}")
    if args.spawn or args.web:
        return _view(out, args)
    return 0


def _print_selection(bag: Path, selection: Selection) -> None:
    contents, tracks = selection.contents, selection.tracks
    print(f"rsrl replay: {bag}: {selection.kind or 'unknown environment'}, {len(contents.episodes)} episodes "
          f"in the bag, {len(contents.risk_reports)} risk report(s)"
          + (f"; replaying {len(tracks)} selected" if len(tracks) != len(contents.episodes) else "")
          + ("; read through the MCAP index (summaries + the chosen episodes' time window)"
             if selection.indexed else ""))


def _write_recording(out: Path, bag: Path, args: argparse.Namespace, selection: Selection,
                     table: RiskTable, curve: List[EpisodeTrack], risk_text: str, notes: List[str]) -> List[str]:
    """Log everything to ``out`` and send the layout; returns the learning curve's entities."""
    import rerun as rr
    import rerun.blueprint as rrb

    from . import replay_metrics

    contents, drawn, kind = selection.contents, selection.drawn, selection.kind
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=f"{bag.stem}")
    rec.save(str(out))
    rec.send_recording_name(f"rsrl replay {bag.name}")
    parameter = (table.parameter, table.unit)
    rows_by_env = {e: step_rows([t for t in drawn if t.env_id == e], parameter) for e in selection.env_ids}
    for e, rows in rows_by_env.items():
        log_static_scene(rec, rr, e, kind, rows)
    with_reward = any(rewards_vary(rows) for rows in rows_by_env.values())
    state = ("pole_angle", "pole angle [deg]")
    for rows in rows_by_env.values():
        log_system(rec, rr, rows)
        log_plots(rec, rr, rows, selection.have_actions, with_reward)
        state = state_signal(rows)[:2]
    return_entities = log_returns(rec, rr, curve, with_frames=not selection.indexed, parameter=parameter)
    # the charts take matplotlib (~2 s); --episode is for looking at one episode quickly
    risk_entities = log_risk(rec, rr, contents, table, risk_text, trained_length(curve, table.parameter),
                             charts=not args.episode)
    metrics_tab, metrics_note = replay_metrics.replay(rec, rr, rrb, bag, table.algorithm,
                                                      None if selection.indexed else selection.frame_times())
    print(metrics_note)
    rec.log("/info", rr.TextDocument(info_markdown(bag, contents, selection.tracks, drawn, selection.n_frames, notes),
                                     media_type=rr.MediaType.MARKDOWN), static=True)
    have = {"system": bool(drawn), "plots": bool(drawn), "actions": selection.have_actions,
            "reward": with_reward, "state": state, "returns": return_entities, "risk": risk_entities,
            "curve_name": curve_name(curve, parameter), "parameter": table.label, "risk_tab": getattr(args, "risk_tab", "table"), "metrics": metrics_tab}
    max_length = max([t.pole_length for t in drawn if not math.isnan(t.pole_length)],
                     default=drawing.ACROBOT_LINK_LENGTH_2 if kind in ("Acrobot", "Pendulum") else 0.5)
    rec.send_blueprint(blueprint(rrb, selection.env_ids, kind or "CartPole", max_length, have,
                                 timeline="bag_time" if selection.indexed else "frame"))
    rec.flush()
    rec.disconnect()  # finishes the .rrd (footer) before anyone opens it
    return return_entities


def _print_summary(selection: Selection, table: RiskTable, return_entities: List[str],
                   worst: Dict[float, Tuple[Tuple[int, int, int], float]],
                   first_frames: Dict[Tuple[int, int, int], int]) -> None:
    drawn = selection.drawn
    steps = sum(len(t.steps) for t in drawn)
    print(f"replayed {len(selection.tracks)} episode(s), {steps} steps in {selection.n_frames} frames"
          f"{'' if selection.have_actions or not drawn else ' (no actions recorded)'}; "
          f"{len(return_entities)} return series; risk table: "
          + (f"{len(table.rows)} " + ("pole length(s)" if table.parameter == "pole_length"
                                        else f"{table.label} value(s)") + " from the "
             + ("evaluator's RiskReport" if table.source == "report" else "replayed eval episodes")
             if table.rows else "no eval episodes"))
    for value, (key, ret) in sorted(worst.items()):
        where = f"frame {first_frames[key]}" if key in first_frames else "not drawn"
        at = (f"{value:g} {table.unit}".rstrip() if table.parameter == "pole_length"
              else f"{table.parameter} = {value:g} {table.unit}".rstrip())
        print(f"  worst counted eval episode at {at}: episode {key[2]}"
              f"{f' (env {key[1]})' if key[1] else ''}, return {ret:g} ({where})")


def _bag_notes(contents, bag: Path, tracks, drawn, recover: bool) -> List[str]:
    """What the replay says about the bag before drawing it: a cut-off end (and, with
    ``recover``, the finished copy written), incomplete or abandoned episodes, problems."""
    notes = []
    ending = contents.unfinished_episodes()  # key -> "abandoned" (reset) or "cut off"
    if contents.truncated:
        partial = [t for t in tracks if not t.finished and ending.get(t.key) == "cut off"]
        abandoned = [t for t in tracks if not t.finished and ending.get(t.key) == "abandoned"]
        notes.append(
            f"warning: {contents.truncation_error} Replaying it as far as it goes: "
            f"{len(tracks) - len(partial) - len(abandoned)} complete episode(s)"
            + (f", {len(partial)} cut off ({', '.join(f'env {t.env_id} episode {t.episode}: {len(t.steps)} steps' for t in partial)})"
               if partial else "")
            + (f", {len(abandoned)} abandoned before their end (a reset or restart began the next one)"
               if abandoned else "") + ".")
        if recover:
            from rsrl_eval_node.bag_reader import recover_bag
            try:
                dst, copied = recover_bag(bag)
                notes.append(f"wrote {dst} ({copied} messages), a finished copy Rerun can open: "
                             f"rerun {dst}")
            except FileExistsError as exc:
                notes.append(f"note: {exc}; the recovered copy is already there")
        else:
            notes.append("note: Rerun cannot open this bag itself (no MCAP summary); use --recover "
                         f"for a finished copy, or `rerun mcap convert --recover {bag} -o x.rrd`.")
    for (_, env_id, episode), record in contents.incomplete.items():   # the recorder's own list
        notes.append(f"incomplete episode: env {env_id} episode {episode}: {record.get('missing', '?')} "
                     "missing in the bag; drawn as far as recorded, not counted as a whole episode.")
    unfinished = [t for t in tracks if not t.finished and not contents.truncated and t.key not in contents.incomplete]
    stopped = [t for t in unfinished if ending.get(t.key) == "cut off"]
    if stopped:
        notes.append(f"note: {len(stopped)} episode(s) have no last step in the bag "
                     "(recording stopped mid-episode); drawn as far as recorded.")
    if len(unfinished) > len(stopped):
        notes.append(f"note: {len(unfinished) - len(stopped)} episode(s) were abandoned before "
                     "their end (a reset or restart began the next one); drawn as far as played.")
    if tracks and not drawn:
        notes.append("note: no EnvStep messages in the selection: only the returns and risk are shown.")
    for p in contents.problems[:5]:
        notes.append(f"note: {p}")
    return notes


def _rerun_binary() -> str:
    """viewer.rerun_binary(), its failures as one-line ReplayErrors."""
    try:
        return viewer.rerun_binary()
    except ImportError:
        raise ReplayError("rerun-sdk's viewer (package rerun_cli) is not installed; "
                          "open the .rrd with another Rerun viewer") from None
    except FileNotFoundError as exc:  # the package without its binary
        raise ReplayError(str(exc)) from None


def _view(out: Path, args) -> int:
    """Open the recording in a viewer that listens on 127.0.0.1 only; wait for it (Ctrl-C ends it).

    The rerun CLI binds 0.0.0.0 unless told otherwise, for the native viewer's own server too,
    so --bind 127.0.0.1 is always passed. The viewer is started in a session of its own and
    stopped through its process group.
    """
    cmd = [_rerun_binary(), "--bind", "127.0.0.1", "--port", str(args.grpc_port)]
    if args.web:
        cmd += ["--web-viewer", "--web-viewer-port", str(args.web_port)]
        print(f"serving the web viewer on http://127.0.0.1:{args.web_port}/?url=rerun%2Bhttp%3A%2F%2F"
              f"127.0.0.1%3A{args.grpc_port}%2Fproxy (localhost only; Ctrl-C stops it)")
    else:
        print("opening the native viewer")
    cmd.append(str(out))

    def stop(signum, frame):  # SIGTERM ends the viewer like Ctrl-C does
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, stop)
    proc = subprocess.Popen(cmd, start_new_session=True)
    try:
        code = proc.wait()
        if code != 0:
            print(f"rsrl replay: the viewer exited with code {code} (no display? use --web, or "
                  f"open {out} elsewhere)", file=sys.stderr)
        return code
    except KeyboardInterrupt:
        # SIGTERM, not SIGINT: started from a background job, the viewer inherits SIGINT as
        # ignored and a SIGINT would only run into the timeout (the 5-10 s stop of --web);
        # the viewer exits on SIGTERM in well under 0.1 s
        try:
            os.killpg(proc.pid, signal.SIGTERM)
            proc.wait(timeout=2)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
        except ProcessLookupError:
            pass
        print("viewer stopped")
        return 0
    finally:
        signal.signal(signal.SIGTERM, previous)
