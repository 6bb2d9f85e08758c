"""Reporter: the evaluator's risk report per pole length (or per value of another parameter). No rclpy.

Counts finished episodes by mode, tallies the eval ones by pole length (by the value of
`parameter` when the evaluator's sweep_parameter names another one, e.g. Pendulum's `m`: an
episode that does not carry it is recorded but left out, said once in the log), builds the RiskReport
message (handed to a `publish` callback) and writes the JSON/CSV/Markdown files beside the bag
through report.py: <bag>.sweep-<n>.* per sweep and the cumulative <bag>.*.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Callable, Optional

from rsrl_eval_node import report as reports
from rsrl_eval_node.sweep_plan import POLE_LENGTH, ReturnTally, SweepPlan, episode_parameters, parameter_unit
from rsrl_msgs.msg import RiskReport, RiskRow

MODES = ("train", "eval")


def risk_report_message(report: reports.Report, stamp: Any = None) -> RiskReport:
    """The RiskReport of `report`, each row naming the episodes it counts."""
    fields = reports.risk_report_fields(report)
    msg = RiskReport()
    if stamp is not None:
        msg.header.stamp = stamp
    msg.algorithm, msg.beta, msg.alphas = fields["algorithm"], fields["beta"], fields["alphas"]
    msg.parameter_name, msg.parameter_unit = report.parameter, report.unit
    msg.rows = [RiskRow(**row) for row in fields["rows"]]
    for row_msg, row in zip(msg.rows, report.rows):
        row_msg.parameter_value = float(row.value)
        row_msg.counted_run_id = [run_id for run_id, _, _ in row.episodes]
        row_msg.counted_env_id = [env_id for _, env_id, _ in row.episodes]
        row_msg.counted_episode = [episode for _, _, episode in row.episodes]
    return msg


class Reporter:
    """The risk reports of one recording (bag_path names the files beside it).

    stream_counts() gives the recording's side of the counts (runs, duplicates dropped, steps
    missed); publish(msg) sends a RiskReport (and records it); stamp() is its header stamp;
    env_kind() the kind the recording has seen ("" before its first step: units from env_spec).
    `parameter` keys the cumulative report (set_parameter: the node's sweep_parameter).
    """

    def __init__(self, alphas, log, *, bag_path: Path, node_name: str,
                 stream_counts: Callable[[], dict], publish: Callable[[RiskReport], None],
                 stamp: Callable[[], Any] = lambda: None, parameter: str = POLE_LENGTH,
                 env_kind: Callable[[], str] = lambda: ""):
        self.alphas = tuple(alphas)
        self.log = log
        self.bag_path, self.node_name = Path(bag_path), node_name
        self._stream_counts, self._publish, self._stamp = stream_counts, publish, stamp
        self._env_kind = env_kind
        self.parameter = parameter
        # every counted eval episode: (its parameters, return, key), and a tally per parameter
        # asked for (built from these the first time, then kept up to date)
        self._eval_episodes: list[tuple[dict, float, Any]] = []
        self._tallies: dict[str, ReturnTally] = {}
        self._said_missing: set[str] = set()   # parameters whose missing episodes the log named
        self.sweeps: list[SweepPlan] = []   # every sweep started, in order (sweep n = sweeps[n-1])
        self.algorithm, self.beta = "", 0.0
        self.episodes_seen = {mode: 0 for mode in MODES}
        self.agent_mode = ""          # mode of the newest episode summary, once seen
        self.dirty = False            # something changed since the last RiskReport

    # --- input --------------------------------------------------------------------------------
    @property
    def follow_tally(self) -> ReturnTally:
        """Every eval episode that carries `parameter`, by its value (the report without a sweep)."""
        return self._tally(self.parameter)

    def _tally(self, parameter: str) -> ReturnTally:
        tally = self._tallies.get(parameter)
        if tally is None:
            tally = self._tallies[parameter] = ReturnTally()
            for values, episode_return, key in self._eval_episodes:
                if parameter in values:
                    tally.add(values[parameter], episode_return, key)
        return tally

    def set_parameter(self, parameter: str) -> None:
        """Key the cumulative report by `parameter` from now on (every eval episode so far that
        carries it counts)."""
        if parameter != self.parameter:
            self.parameter = parameter
            self.dirty = True

    def episode(self, summary: dict, key) -> Optional[tuple]:
        """A recorded EpisodeSummary (decoded fields); (parameters, return, key) if it is an
        eval episode with a finite return (parameters: sweep_plan.episode_parameters), else None."""
        mode, episode_return = summary["mode"], float(summary["episode_return"])
        pole_length = float(summary["pole_length"])
        if summary["algorithm"]:  # the agent's, also when no eval episode ever comes
            self.algorithm, self.beta = summary["algorithm"], float(summary["beta"])
        if mode not in MODES:
            self.log.warning(
                f"episode {key.env_id}/{key.episode} has mode {mode!r}, not one of {MODES}: "
                "recorded, not counted", throttle_duration_sec=5.0)
            return None
        self.episodes_seen[mode] += 1
        self.agent_mode = mode
        if mode != "eval":
            return None
        if not math.isfinite(episode_return):
            self.log.warning(
                f"eval episode {key.env_id}/{key.episode} has return {episode_return} and "
                f"pole_length {pole_length}: recorded, not counted")
            return None
        values = episode_parameters(summary)
        self._eval_episodes.append((values, episode_return, key))
        for parameter, tally in self._tallies.items():
            if parameter in values:
                tally.add(values[parameter], episode_return, key)
        if self.parameter not in values and self.parameter not in self._said_missing:
            self._said_missing.add(self.parameter)
            carried = ", ".join(sorted(values)) or "none"
            self.log.info(
                f"eval episodes without {self.parameter} (e.g. {key.env_id}/{key.episode} of "
                f"{self._env_kind() or 'the env'}; its parameters: {carried}) are recorded, not in "
                f"the report by {self.parameter}; set sweep_parameter to one of them to count them "
                "(said once)")
        self.dirty = True
        return values, episode_return, key

    def set_alphas(self, alphas) -> None:
        self.alphas = tuple(alphas)
        self.dirty = True

    def sweep_started(self, plan: SweepPlan) -> None:
        self.sweeps.append(plan)
        self.dirty = True

    # --- reports ------------------------------------------------------------------------------
    def _counts(self, tally: ReturnTally) -> dict:
        stream = self._stream_counts()
        return {
            "bag": str(self.bag_path),
            "node": self.node_name,
            "runs": stream["runs"],
            "eval_episodes_seen": self.episodes_seen["eval"],
            "train_episodes_seen": self.episodes_seen["train"],
            "eval_episodes_not_in_report": self.episodes_seen["eval"] - len(tally),
            "duplicate_steps_dropped": stream["duplicate_steps_dropped"],
            "duplicate_actions_dropped": stream["duplicate_actions_dropped"],
            "env_steps_missed": stream["env_steps_missed"],
        }

    def _build(self, tally: ReturnTally, info: dict, parameter: str, unit: str) -> reports.Report:
        return reports.build_report(tally.returns_by_length(), self.alphas, algorithm=self.algorithm,
                                    beta=self.beta, episodes_by_length=tally.episodes_by_length(), info=info,
                                    parameter=parameter, unit=unit)

    def cumulative_report(self) -> reports.Report:
        """Every eval episode of the recording by pole length (by `parameter`): the sweeps' and
        those run by hand (a value set with `ros2 param set`); written to <bag>.json/.csv/.md."""
        info = {"source": "all eval episodes",
                "sweep": self.sweep_info(len(self.sweeps)) if self.sweeps else None,
                "sweeps": [self.sweep_info(n) for n in range(1, len(self.sweeps) + 1)],
                **self._counts(self.follow_tally)}
        return self._build(self.follow_tally, info, self.parameter,
                           parameter_unit(self.parameter, self._env_kind()))

    def sweep_report(self, number: int) -> reports.Report:
        """The counted episodes of sweep `number` (1-based); written to <bag>.sweep-<n>.*."""
        plan = self.sweeps[number - 1]
        info = {"source": f"sweep {number}", "sweep": self.sweep_info(number), **self._counts(plan.tally)}
        return self._build(plan.tally, info, plan.parameter, plan.unit)

    def sweep_info(self, number: int) -> dict:
        return {"number": number, **self.sweeps[number - 1].as_dict()}

    def current_report(self) -> reports.Report:
        """What the RiskReport topic shows: the latest sweep's rows once a sweep has started,
        every eval episode before that."""
        return self.sweep_report(len(self.sweeps)) if self.sweeps else self.cumulative_report()

    def publish(self, report: reports.Report | None = None) -> reports.Report:
        report = report or self.current_report()
        self._publish(risk_report_message(report, self._stamp()))
        self.dirty = False
        return report

    def publish_if_changed(self) -> None:
        if self.dirty:
            self.publish()

    # --- files --------------------------------------------------------------------------------
    def write_files(self, report: reports.Report, label: str | None = None) -> dict:
        try:
            return reports.write_report_files(report, self.bag_path, label)
        except OSError as error:
            self.log.error(f"could not write the report beside {self.bag_path}: {error}")
            return {}

    def write_sweep_and_cumulative_files(self) -> dict:
        """<bag>.sweep-<n>.* for the latest sweep (never overwritten by a later one) and the
        cumulative <bag>.*; returns the sweep's paths."""
        number = len(self.sweeps)
        paths = self.write_files(self.sweep_report(number), f"sweep-{number}")
        self.write_files(self.cumulative_report())
        return paths

    def write_final_files(self) -> tuple[reports.Report, dict]:
        """At shutdown: the running sweep's part so far, and the cumulative report (returned
        with its paths)."""
        if self.sweeps and self.sweeps[-1].running:
            self.write_files(self.sweep_report(len(self.sweeps)), f"sweep-{len(self.sweeps)}")
        report = self.cumulative_report()
        return report, self.write_files(report)

    # --- the sweep's ends (SweepDriver hooks) -------------------------------------------------
    def level_done(self, plan: SweepPlan) -> None:
        report = self.publish()
        level = plan.lengths[plan.level - 1]
        row = next((r for r in report.rows if abs(r.value - level) < 1e-9), None)
        mean = f", mean return {float(row.summary.mean):.2f}" if row is not None else ""
        self.log.info(f"sweep: {plan.parameter} {plan.label(level)} done ({plan.episodes_per_length} episodes"
                      f"{mean}); {plan.progress()}")

    def sweep_done(self, plan: SweepPlan) -> None:
        paths = self.write_sweep_and_cumulative_files()
        self.log.info(
            f"sweep {len(self.sweeps)} done; report in {', '.join(str(p) for p in paths.values())} "
            f"(all eval episodes so far: {self.bag_path.with_suffix('.json').name})\n"
            + reports.to_markdown(self.sweep_report(len(self.sweeps))))

    def sweep_failed(self, plan: SweepPlan) -> None:
        self.publish()
        self.write_sweep_and_cumulative_files()

