"""Which evaluation returns count, and the pole-length sweep as a small state machine. No rclpy.

:class:`ReturnTally` groups finished episodes' returns by the pole length they ran with.
:class:`SweepPlan` walks a list of pole lengths::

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
"""
from __future__ import annotations

import math
from typing import Dict, List, Optional, Sequence, Tuple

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


def check_sweep_lengths(lengths: Sequence[float]) -> Optional[str]:
    """None if ``lengths`` is a usable sweep (finite, > 0, no repeats); else the reason."""
    seen = set()
    for value in lengths:
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
            return f"must hold finite numbers of metres, got {value!r}"
        if value <= 0:
            return f"must hold positive lengths in metres, got {value}"
        key = length_key(value)
        if key in seen:
            return f"lists {value:g} m twice (each length is one row of the report)"
        seen.add(key)
    return None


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
    """A sweep over pole lengths, ``episodes_per_length`` counted evaluation episodes each."""

    def __init__(self, lengths: Sequence[float], episodes_per_length: int, seed: int = 0):
        lengths = [float(v) for v in lengths]
        if not lengths:
            raise ValueError("a sweep needs at least one pole length")
        reason = check_sweep_lengths(lengths)
        if reason is not None:
            raise ValueError(f"sweep lengths {reason}")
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
            return f"done: {total} lengths x {self.episodes_per_length} episodes"
        return (f"level {self.level + 1}/{total}, pole_length {self.lengths[self.level]:g} m, "
                f"{self.counted}/{self.episodes_per_length} episodes")

    def as_dict(self) -> Dict[str, object]:
        """For the JSON report."""
        return {"lengths": list(self.lengths), "episodes_per_length": self.episodes_per_length,
                "seed": self.seed, "reset_seeds": [level_seed(self.seed, n) for n in range(len(self.lengths))],
                "status": self.status, "level": self.level, "error": self.error}
