"""Which evaluation returns count, and the parameter sweep as a small state machine. No rclpy.

:class:`ReturnTally` groups finished episodes' returns by the value of one physical parameter
they ran with (the pole length unless a sweep names another, e.g. Pendulum's mass ``m``;
:func:`episode_parameters` reads them from an EpisodeSummary).
:class:`SweepPlan` walks a list of values of that parameter (pole lengths here)::

    plan = SweepPlan([0.3, 0.5], episodes_per_length=100, seed=1)
    plan.current_length            # 0.3: the node sets the env's pole_length to it, then
    plan.reset_seed                # resets the env (env/reset) with this seed ...
    plan.level_started(run_id, {0: 41})   # ... whose answer names the episodes it started
    plan.count(0.3, 187.0, (run_id, 0, 41)) # COUNTED ... LEVEL_DONE after the 100th; then the next length
    plan.finished, plan.failed, plan.tally

Reproducible levels: the reset at each level restarts the env's episode seed streams from
level_seed(seed, level), and only the episodes that start at that reset or after it in the same
run (key >= the reset's episode, per environment) and ran with the level's length are counted.
So the counted episodes of a level are the first `episodes_per_length` episodes of those
streams: a function of (seeds, level, index within the level) only, not of how many episodes
ran before or how long the switch took (docs/reproducibility.md). Summaries that arrive before
the reset's answer are held and offered once it is known.
Without a reset (``length_requested()``, the older protocol): counting starts when the length
was sent, and only the episode's pole length decides.

``SweepPlan(values, n, parameter="m", unit="kg")`` sweeps another physical parameter the same
way: ``lengths``/``current_length`` then hold its values, and count() takes the value of that
parameter the episode ran with. :func:`resolve_sweep_values` says which values a sweep takes
from the evaluator's parameters (sweep_values, sweep_pole_lengths), :func:`parameter_unit` the
unit to label it with.
"""
from __future__ import annotations

import math
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np

EpisodeKey = Tuple[int, ...]  # (run_id, env_id, episode), as stream_keys.EpisodeKey

# Pole lengths are equal when they agree to 1e-9 m; the env stamps the exact double it was
# given, so this only absorbs text round trips (e.g. "0.30000000000000004").
LENGTH_DECIMALS = 9

NOT_COUNTED = "not_counted"
COUNTED = "counted"
LEVEL_DONE = "level_done"
SWEEP_DONE = "sweep_done"


def level_seed(sweep_seed: int, level: int) -> int:
    """The env/reset seed of sweep level `level` (0-based): numpy SeedSequence(sweep_seed,
    spawn_key=(level,)), 30 bits (the env node takes seeds below 2^31 and adds the env index)."""
    state = np.random.SeedSequence(int(sweep_seed), spawn_key=(int(level),)).generate_state(1, np.uint32)
    return int(state[0]) >> 2


def length_key(pole_length: float) -> float:
    return round(float(pole_length), LENGTH_DECIMALS)


def _check_levels(values: Sequence[float], numbers: str, twice: str, positive: bool) -> Optional[str]:
    """The one check behind check_sweep_lengths and check_sweep_values: finite numbers (positive
    if asked), no two the same report row (length_key)."""
    seen = set()
    for value in values:
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
            return f"must hold finite numbers{numbers}, got {value!r}"
        if positive and value <= 0:
            return f"must hold positive lengths in metres, got {value}"
        key = length_key(value)
        if key in seen:
            return f"lists {value:g}{twice}"
        seen.add(key)
    return None


def check_sweep_lengths(lengths: Sequence[float]) -> Optional[str]:
    """None if ``lengths`` is a usable sweep (finite, > 0, no repeats); else the reason."""
    return _check_levels(lengths, " of metres", " m twice (each length is one row of the report)", positive=True)


POLE_LENGTH = "pole_length"


def check_sweep_values(values: Sequence[float], parameter: Optional[str] = None) -> Optional[str]:
    """None if ``values`` is a usable sweep of ``parameter`` (finite, no repeats; pole lengths
    also > 0: check_sweep_lengths; None: any parameter); else the reason. Ranges are the env
    kind's (EnvSpec)."""
    if parameter == POLE_LENGTH:
        return check_sweep_lengths(values)
    return _check_levels(values, "", " twice (each value is one row of the report)", positive=False)


def check_parameter_name(name: str) -> Optional[str]:
    """None if ``name`` is a physical parameter of some env kind (rsrl_common.env_spec), else why not."""
    from rsrl_common.env_spec import ALL_ENV_SPECS

    known = sorted({p for spec in ALL_ENV_SPECS.values() for p in spec.parameter_names})
    if name not in known:
        return f"must name a physical parameter of an env kind ({', '.join(known)}), got {name!r}"
    return None


def parameter_unit(parameter: str, env_kind: str = "") -> str:
    """The SI unit of ``parameter`` (env_spec): that of env_kind's parameter if the kind is known
    and has it, else the unit every kind with that parameter agrees on; "" if none is known
    (or the parameter is dimensionless)."""
    from rsrl_common.env_spec import ALL_ENV_SPECS

    if parameter == POLE_LENGTH:
        return "m"
    spec = ALL_ENV_SPECS.get(env_kind)
    if spec is not None and parameter in spec.parameter_names:
        return spec.parameter(parameter).unit
    units = {s.parameter(parameter).unit for s in ALL_ENV_SPECS.values() if parameter in s.parameter_names}
    return units.pop() if len(units) == 1 else ""


def resolve_sweep_values(parameter: str, sweep_values: Sequence[float],
                         sweep_pole_lengths: Sequence[float]) -> Tuple[Optional[List[float]], Optional[str]]:
    """The values a sweep of ``parameter`` takes, and None; or None and why the combination is refused.

    ``sweep_values`` are the values of any sweep_parameter; ``sweep_pole_lengths`` (the older
    parameter) are a pole_length sweep's values only. Set one of them: both non-empty is
    ambiguous (refused, even if they agree), and sweep_pole_lengths with another parameter is
    refused too (it would sweep nothing the name says)."""
    values, lengths = [float(v) for v in sweep_values], [float(v) for v in sweep_pole_lengths]
    if values and lengths:
        return None, ("both sweep_values and sweep_pole_lengths are set: which values? set the "
                      "other one to [] (sweep_pole_lengths is the older name of a pole_length "
                      "sweep's values)")
    if lengths and parameter != POLE_LENGTH:
        return None, (f"sweep_pole_lengths is set but sweep_parameter is {parameter!r}: give the "
                      f"{parameter} values in sweep_values and set sweep_pole_lengths to []")
    chosen, source = (values, "sweep_values") if values else (lengths, "sweep_pole_lengths")
    if not chosen:
        return None, ("no sweep lengths: set the parameter sweep_pole_lengths (or sweep_values) first"
                      if parameter == POLE_LENGTH else
                      f"no sweep values: set the parameter sweep_values ({parameter} values) first")
    reason = check_sweep_values(chosen, parameter)
    if reason is not None:
        return None, f"{source} {reason}"
    return chosen, None


def episode_parameters(summary: Mapping[str, Any]) -> Dict[str, float]:
    """The physical parameters an EpisodeSummary (decoded fields) says its episode ran with:
    parameter_names/values, and pole_length from its own field when it is a number (NaN: the
    kind has none). Non-finite values are left out."""
    out: Dict[str, float] = {}
    # decoded CDR fields are lists (strings) and numpy arrays (numbers): no truth tests on them
    names = summary.get("parameter_names")
    values = summary.get("parameter_values")
    names, values = list(names) if names is not None else [], list(values) if values is not None else []
    for name, value in zip(names, values):
        if math.isfinite(float(value)):
            out[str(name)] = float(value)
    pole_length = float(summary.get("pole_length", math.nan))
    if math.isfinite(pole_length):
        out[POLE_LENGTH] = pole_length
    else:
        out.pop(POLE_LENGTH, None)
    return out


class ReturnTally:
    """Returns (and episode keys) grouped by pole length, in arrival order within a length."""

    def __init__(self) -> None:
        self._returns: Dict[float, List[float]] = {}
        self._episodes: Dict[float, List[EpisodeKey]] = {}

    def add(self, pole_length: float, episode_return: float,
            episode: EpisodeKey = (0, 0)) -> None:
        if not math.isfinite(episode_return):
            raise ValueError(f"episode return must be finite, got {episode_return}")
        key = length_key(pole_length)
        self._returns.setdefault(key, []).append(float(episode_return))
        self._episodes.setdefault(key, []).append(tuple(int(v) for v in episode))

    def returns_by_length(self) -> Dict[float, List[float]]:
        return {k: list(self._returns[k]) for k in sorted(self._returns)}

    def episodes_by_length(self) -> Dict[float, List[EpisodeKey]]:
        return {k: list(self._episodes[k]) for k in sorted(self._episodes)}

    def count(self, pole_length: Optional[float] = None) -> int:
        if pole_length is None:
            return sum(len(v) for v in self._returns.values())
        return len(self._returns.get(length_key(pole_length), ()))

    def __len__(self) -> int:
        return self.count()


class SweepPlan:
    """A sweep over values of ``parameter`` (pole lengths by default), ``episodes_per_length``
    counted evaluation episodes each; ``unit`` labels the values (``parameter_unit``)."""

    def __init__(self, lengths: Sequence[float], episodes_per_length: int, seed: int = 0,
                 parameter: str = POLE_LENGTH, unit: Optional[str] = None):
        lengths = [float(v) for v in lengths]
        if not lengths:
            raise ValueError("a sweep needs at least one pole length" if parameter == POLE_LENGTH
                             else f"a sweep needs at least one value of {parameter}")
        reason = check_sweep_values(lengths, parameter)
        if reason is not None:
            raise ValueError(f"sweep {'lengths' if parameter == POLE_LENGTH else 'values'} {reason}")
        self.parameter = str(parameter)
        self.unit = parameter_unit(parameter) if unit is None else str(unit)
        if int(episodes_per_length) < 1:
            raise ValueError(f"episodes per length must be >= 1, got {episodes_per_length}")
        self.lengths: Tuple[float, ...] = tuple(lengths)
        self.episodes_per_length = int(episodes_per_length)
        self.level = 0            # index into lengths of the level being collected
        self.counted = 0          # episodes counted at the current level
        self.requested = False    # counting has started at the current level
        self.seed = int(seed)
        self.start: Optional[Tuple[int, Dict[int, int]]] = None   # (run_id, {env_id: first episode})
        self.early: List[Tuple[float, float, EpisodeKey]] = []   # summaries before the reset's answer
        self.awaiting = False     # the current level's reset is on its way
        self.error: Optional[str] = None
        self.tally = ReturnTally()

    @property
    def values(self) -> Tuple[float, ...]:
        """The sweep's values of ``parameter`` (the same tuple as ``lengths``)."""
        return self.lengths

    def label(self, value: float) -> str:
        """``value`` with the unit, e.g. "0.3 m", "2.5 kg", "0.5" (dimensionless)."""
        return f"{value:g} {self.unit}" if self.unit else f"{value:g}"

    # --- state ------------------------------------------------------------------------------
    @property
    def finished(self) -> bool:
        return self.error is None and self.level >= len(self.lengths)

    @property
    def failed(self) -> bool:
        return self.error is not None

    @property
    def running(self) -> bool:
        return not (self.finished or self.failed)

    @property
    def current_length(self) -> Optional[float]:
        return self.lengths[self.level] if self.running else None

    @property
    def status(self) -> str:
        return "failed" if self.failed else "done" if self.finished else "running"

    @property
    def reset_seed(self) -> int:
        """The seed the current level resets the env with (level_seed)."""
        return level_seed(self.seed, self.level)

    # --- transitions ------------------------------------------------------------------------
    def length_requested(self) -> None:
        """The current length was sent to the environment: count its episodes from now on
        (without a reset: the older protocol, not reproducible across runs)."""
        if self.running:
            self.requested = True
            self.start = None

    def awaiting_reset(self) -> None:
        """The current level's reset was sent: hold its summaries until level_started()."""
        if self.running:
            self.early = []
            self.awaiting = True

    def level_started(self, run_id: int, first_episodes: Dict[int, int]) -> List[str]:
        """The env was reset for the current level: count the episodes of run `run_id` from
        first_episodes[env_id] on. Returns the outcomes of the summaries held meanwhile."""
        if not self.running:
            return []
        self.start = (int(run_id), {int(k): int(v) for k, v in first_episodes.items()})
        self.requested = True
        held, self.early = self.early, []
        self.awaiting = False
        outcomes = []
        for pole_length, episode_return, episode in held:
            outcome = self.count(pole_length, episode_return, episode)
            outcomes.append(outcome)
            if outcome in (LEVEL_DONE, SWEEP_DONE):
                break   # the rest ran with this level's length: no later level counts them
        return outcomes

    def _after_start(self, episode: EpisodeKey) -> bool:
        if self.start is None:
            return True
        run_id, first = self.start
        return len(episode) == 3 and episode[0] == run_id and episode[1] in first and \
            episode[2] >= first[episode[1]]

    def count(self, pole_length: float, episode_return: float,
              episode: EpisodeKey = (0, 0)) -> str:
        """Offer one finished evaluation episode; returns NOT_COUNTED, COUNTED, LEVEL_DONE or SWEEP_DONE.

        After LEVEL_DONE the plan is at the next length (``requested`` is False again).
        """
        if self.running and not self.requested and self.awaiting:
            if length_key(pole_length) == length_key(self.lengths[self.level]):
                self.early.append((float(pole_length), float(episode_return), tuple(int(v) for v in episode)))
            return NOT_COUNTED
        if not (self.running and self.requested):
            return NOT_COUNTED
        if length_key(pole_length) != length_key(self.lengths[self.level]) or not self._after_start(episode):
            return NOT_COUNTED
        self.tally.add(self.lengths[self.level], episode_return, episode)
        self.counted += 1
        if self.counted < self.episodes_per_length:
            return COUNTED
        self.level += 1
        self.counted = 0
        self.requested = False
        self.start = None
        return SWEEP_DONE if self.finished else LEVEL_DONE

    def fail(self, reason: str) -> None:
        if self.running:
            self.error = str(reason)

    # --- description ------------------------------------------------------------------------
    def progress(self) -> str:
        total = len(self.lengths)
        if self.failed:
            return f"failed at level {self.level + 1}/{total}: {self.error}"
        if self.finished:
            what = "lengths" if self.parameter == POLE_LENGTH else f"{self.parameter} values"
            return f"done: {total} {what} x {self.episodes_per_length} episodes"
        return (f"level {self.level + 1}/{total}, {self.parameter} {self.label(self.lengths[self.level])}, "
                f"{self.counted}/{self.episodes_per_length} episodes")

    def as_dict(self) -> Dict[str, object]:
        """For the JSON report. A pole_length sweep as always ("lengths"); another parameter's
        names it ("parameter", "unit") and lists "values" instead."""
        values: Dict[str, object] = {"lengths": list(self.lengths)} if self.parameter == POLE_LENGTH else {
            "parameter": self.parameter, "unit": self.unit, "values": list(self.lengths)}
        return {**values, "episodes_per_length": self.episodes_per_length,
                "seed": self.seed, "reset_seeds": [level_seed(self.seed, n) for n in range(len(self.lengths))],
                "status": self.status, "level": self.level, "error": self.error}
