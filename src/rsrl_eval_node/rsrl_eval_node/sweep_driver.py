"""SweepDriver: runs a SweepPlan against the env node's services. No rclpy.

For each level: (first, once) read the env's value of the swept parameter (pole_length unless
the sweep names another, e.g. Pendulum's `m`) to set back afterwards, set the level's value,
reset the env with the level's seed, then count episodes until the plan moves on; at the end set
the value back and say whether the node should exit. The services come as an
:class:`EnvServices` (the node wraps its clients and futures in one); every call returns at once
and its answer arrives as a callback, so the driver never waits.
"""
from __future__ import annotations

import math
from typing import Any, Callable, Dict, Mapping, Optional, Protocol, Union

from rsrl_common.env_spec import ALL_ENV_SPECS, ENV_SPECS
from rsrl_common.run_id import run_id_text
from rsrl_eval_node.sweep_plan import (
    LEVEL_DONE,
    NOT_COUNTED,
    POLE_LENGTH,
    SWEEP_DONE,
    SweepPlan,
    parameter_unit,
)

CANCEL_SWEEP_SERVICE = "eval/cancel_sweep"
# How often the driver looks for the env's parameter service while it is not there yet.
WAIT_PERIOD_S = 0.2


class EnvServices(Protocol):
    """The env node's parameter and reset services, answered through callbacks."""

    set_service_name: str
    reset_service_name: str

    def ready(self) -> bool:
        """The parameter service is there."""

    def get_parameter(self, name: str, done: Callable[[Optional[float], bool], None]) -> None:
        """Ask for the double parameter `name`; done(value, False), or done(None, missing) if
        it could not be read (missing: the env node answered that it has no such parameter)."""

    def set_parameter(self, name: str, value: float,
                      done: Callable[[Optional[str], Optional[str]], None]) -> None:
        """Set the double parameter `name`; done(error, refusal): both None when the env took it."""

    def reset(self, seed: int, done: Callable[[Optional[str], int, Dict[int, int]], None]) -> None:
        """env/reset with `seed`; done(error, run_id, {env_id: first episode}), error None if it worked."""


class SweepDriver:
    """One sweep at a time: start(), episode() per counted eval episode, cancel(), shutdown().

    Hooks (all called with the plan): started, level_done, sweep_done, sweep_failed; request_exit(code)
    once a sweep has ended when exit_when_done() is true. Timers come from start_timer(period,
    callback) -> handle and cancel_timer(handle); now() is in seconds.
    """

    def __init__(self, log, *, start_timer: Callable[[float, Callable[[], None]], Any],
                 cancel_timer: Callable[[Any], None], now: Callable[[], float],
                 env_timeout: Callable[[], float], exit_when_done: Callable[[], bool],
                 request_exit: Callable[[int], None],
                 started: Callable[[SweepPlan], None] = lambda plan: None,
                 level_done: Callable[[SweepPlan], None] = lambda plan: None,
                 sweep_done: Callable[[SweepPlan], None] = lambda plan: None,
                 sweep_failed: Callable[[SweepPlan], None] = lambda plan: None):
        self.log = log
        self._start_timer, self._cancel_timer, self._now = start_timer, cancel_timer, now
        self._env_timeout, self._exit_when_done, self._request_exit = env_timeout, exit_when_done, request_exit
        self._started, self._level_done = started, level_done
        self._sweep_done, self._sweep_failed = sweep_done, sweep_failed
        self.plan: SweepPlan | None = None
        self.env: EnvServices | None = None
        self.exit_requested = False
        self.shutting_down = False
        self._length_before: Optional[float] = None
        self._ask_length_before = False
        self._wait_timer = None
        self._wait_started = 0.0

    @property
    def running(self) -> bool:
        return self.plan is not None and self.plan.running

    # --- start and stop -----------------------------------------------------------------------
    def start(self, lengths, episodes_per_length: int, seed: int, env: Callable[[], EnvServices], *,
              restore: bool = True, env_kind: str = "", agent_mode: str = "",
              parameter: str = POLE_LENGTH, source: Optional[str] = None) -> tuple[bool, str]:
        """Start a sweep of `parameter` over the values `lengths`, or say why not. `env` makes
        the services only once the sweep is accepted (a refused start leaves the graph as it
        was); env_kind and agent_mode are what the recording has seen so far ("" if nothing).
        `source` names the evaluator parameter the values came from (in refusals)."""
        if self.running:
            return False, f"a sweep is already running ({self.plan.progress()})"
        if self.exit_requested:
            return False, "the node is shutting down (exit_when_done)"
        lengths = list(lengths)
        source = source or ("sweep_pole_lengths" if parameter == POLE_LENGTH else "sweep_values")
        if not lengths:
            return False, ("no sweep lengths: set the parameter sweep_pole_lengths first"
                           if parameter == POLE_LENGTH else
                           f"no sweep values: set the parameter sweep_values ({parameter} values) first")
        reason = self.check_values(lengths, parameter, env_kind)
        if reason is not None:
            return False, f"{source}: {reason} (the env node runs {env_kind})"
        if agent_mode == "train":
            return False, ("the agent is training (its newest episode was a training episode): a "
                           f"sweep would change the {parameter.replace('_', ' ')} under it; switch it "
                           "to eval first, e.g. ros2 param set /rsrl_agent mode eval")
        unit = parameter_unit(parameter, env_kind)
        self.plan = SweepPlan(lengths, episodes_per_length, seed=seed, parameter=parameter, unit=unit)
        self._started(self.plan)
        self.env = env()
        self._length_before = None
        self._ask_length_before = bool(restore)
        self._request_length()
        what = ("pole lengths" if parameter == POLE_LENGTH else f"values of {parameter}")
        return True, (f"sweep over {len(lengths)} {what} {lengths}{' ' + unit if unit else ''}, "
                      f"{self.plan.episodes_per_length} eval episodes each, sweep_seed "
                      f"{self.plan.seed}, via {self.env.set_service_name} and "
                      f"{self.env.reset_service_name}")

    @staticmethod
    def check_values(values, parameter: str, env_kind: str) -> Optional[str]:
        """None if the env kind (known once an env step has arrived; "" otherwise: then only the
        env node can refuse) has `parameter` and takes every value, else the reason (env_spec)."""
        spec = ALL_ENV_SPECS.get(env_kind)
        if spec is None:
            return None
        for value in values:
            if parameter == POLE_LENGTH and env_kind in ENV_SPECS:   # CartPole, Acrobot: as always
                reason = spec.check_length(value)
            else:
                reason = spec.check_parameter(parameter, value)
            if reason is not None:
                return reason
        return None

    def cancel(self) -> tuple[bool, str]:
        if not self.running:
            return False, "no sweep is running"
        progress = self.plan.progress()
        self._stop_waiting()
        self._fail(f"cancelled through {CANCEL_SWEEP_SERVICE} ({progress})")
        return True, f"sweep cancelled ({progress})"

    def shutdown(self) -> None:
        """The node is stopping: send nothing more, and no exit request."""
        self.shutting_down = True
        self._stop_waiting()

    def finish(self, failed: bool) -> None:
        """A sweep has ended (or could not start): exit if exit_when_done."""
        if self.shutting_down:
            return
        if self._exit_when_done() and not self.exit_requested:
            code = 1 if failed else 0
            self.log.info(f"exit_when_done: shutting down (exit code {code})")
            self.exit_requested = True
            self._request_exit(code)

    # --- episodes -----------------------------------------------------------------------------
    def episode(self, parameters: Union[float, Mapping[str, float]], episode_return: float, key) -> None:
        """A finished eval episode (counted if the plan takes it): `parameters` are the physical
        parameters it ran with (sweep_plan.episode_parameters), or its pole length."""
        if self.plan is not None:
            if isinstance(parameters, Mapping):
                value = float(parameters.get(self.plan.parameter, math.nan))
            else:
                value = float(parameters) if self.plan.parameter == POLE_LENGTH else math.nan
            self._outcome(self.plan.count(value, episode_return, key), key, value)

    def _outcome(self, outcome: str, key=None, pole_length: float = 0.0) -> bool:
        """Act on a SweepPlan.count() outcome; True if the level (or the sweep) ended."""
        if outcome == LEVEL_DONE:
            self._level_done(self.plan)
            self._request_length()
            return True
        if outcome == SWEEP_DONE:
            self._level_done(self.plan)
            self._sweep_done(self.plan)
            self._restore_length(lambda: self.finish(failed=False))
            return True
        if outcome == NOT_COUNTED and self.running and key is not None:
            self.log.debug(f"eval episode {key} at {self.plan.parameter} {self.plan.label(pole_length)} "
                           f"not counted ({self.plan.progress()})")
        return False

    # --- the env's services -------------------------------------------------------------------
    def _request_length(self) -> None:
        """Send the current level's length to the env (after its service appears); never waits."""
        if self.shutting_down:
            return
        env, plan = self.env, self.plan
        if env.ready():
            self._stop_waiting()
            if self._ask_length_before:   # first the value to set back afterwards
                self._ask_length_before = False
                env.get_parameter(plan.parameter,
                                  lambda value, missing=False: self._on_length_before(value, plan, missing))
                return
            length = plan.current_length
            env.set_parameter(plan.parameter, length,
                              lambda error, refusal: self._on_length_set(error, refusal, plan, length))
            plan.awaiting_reset()
            self.log.info(f"sweep: setting {plan.parameter} {plan.label(length)} on {env.set_service_name} "
                          f"({plan.progress()})")
            return
        now = self._now()
        if self._wait_timer is None:
            self._wait_started = now
            self._wait_timer = self._start_timer(WAIT_PERIOD_S, self._request_length)
            self.log.info(f"sweep: waiting for {env.set_service_name}")
        elif now - self._wait_started > self._env_timeout():
            self._stop_waiting()
            self._fail(f"no parameter service {env.set_service_name} after {self._env_timeout():g} s: "
                       "is the env node running, and is env_node its name (in this node's namespace)?")

    def _stop_waiting(self) -> None:
        if self._wait_timer is not None:
            self._cancel_timer(self._wait_timer)
            self._wait_timer = None

    def _on_length_before(self, value: Optional[float], plan: SweepPlan, missing: bool = False) -> None:
        if plan is not self.plan or not plan.running:
            return
        if missing:
            self._fail(f"the env node has no parameter {plan.parameter} (is sweep_parameter one of "
                       "its physical parameters? ros2 param list shows them)")
            return
        if value is not None:
            self._length_before = value
        else:
            self.log.warning(f"sweep: could not read the env's {plan.parameter}; it keeps the "
                             "sweep's last value afterwards")
        self._request_length()

    def _on_length_set(self, error: Optional[str], refusal: Optional[str], plan: SweepPlan,
                       length: float) -> None:
        if plan is not self.plan or not plan.running:
            return
        if error is not None:
            self._fail(f"setting {plan.parameter} {plan.label(length)} failed: {error}")
            return
        if refusal is not None:
            self._fail(f"the env node refused {plan.parameter} {plan.label(length)}: {refusal}")
            return
        seed, level = plan.reset_seed, plan.level
        self.env.reset(seed, lambda failure, run_id, first: self._on_level_reset(failure, run_id, first,
                                                                                   plan, level, seed))
        self.log.info(f"sweep: {plan.parameter} {plan.label(length)} set; resetting the env with seed {seed} "
                      f"({plan.progress()})")

    def _on_level_reset(self, failure: Optional[str], run_id: int, first: Dict[int, int],
                        plan: SweepPlan, level: int, seed: int) -> None:
        if plan is not self.plan or not plan.running or plan.level != level:
            return
        if failure is not None:
            self._fail(f"resetting the env with seed {seed} failed: {failure}")
            return
        self.log.info(
            f"sweep: env reset with seed {seed} (run {run_id_text(run_id)}, episode "
            f"{sorted(set(first.values()))} starts now); counting eval episodes from there ({plan.progress()})")
        for outcome in plan.level_started(run_id, first):
            if self._outcome(outcome):
                break

    def _fail(self, reason: str) -> None:
        self.plan.fail(reason)
        self.log.error(f"sweep stopped: {reason}")
        self._sweep_failed(self.plan)
        self._restore_length(lambda: self.finish(failed=True))

    def _restore_length(self, then: Callable[[], None]) -> None:
        """Set the env's swept parameter back to its value before the sweep (restore_pole_length),
        then call `then` (also when there is nothing to restore or the call fails)."""
        length, self._length_before = self._length_before, None
        if length is None or self.env is None or not self.env.ready():
            then()
            return
        plan = self.plan

        def restored(error: Optional[str], refusal: Optional[str]) -> None:
            if error is None and refusal is None:
                self.log.info(f"sweep: {plan.parameter} set back to {plan.label(length)} (restore_pole_length)")
            else:
                self.log.warning(f"sweep: could not set {plan.parameter} back to {plan.label(length)}")
            then()

        self.env.set_parameter(plan.parameter, length, restored)
