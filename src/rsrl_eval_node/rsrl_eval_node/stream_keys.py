"""The evaluator's bookkeeping of what it has recorded: duplicates, gaps, held-back summaries.

Pure Python (no rclpy): the eval node is an adapter that feeds each message's keys in here and
records what comes back. Tested in tests/test_stream_keys.py without ROS.

An entry of an EnvStep or Action is keyed by (run_id, env_id, episode, step); an episode by
(run_id, env_id, episode) -- see rsrl_common.run_id: episode counters restart with each run of
the env node, so (env_id, episode) alone repeats across restarts.

- Duplicates: the env node republishes an unanswered step (resend_period) and the agent answers
  it again, so an entry equal to the last one recorded for its (run_id, env_id) is a duplicate:
  left out and counted.
- Gaps: within one run, steps arrive in order; a step further on than the next expected one
  means the steps between never reached the recorder (counted as missed). The first entry of a
  (run_id, env_id) is never a gap: the recorder may have joined the run late, and DDS discovery
  routinely swallows the first message a new publisher sends.
- Held-back summaries: one queue per topic, so a recorder can take an episode's EpisodeSummary
  before its last EnvStep or before the agent's answer to that step (the Action topic); the
  summary is held until both are recorded, and writing it flushes the episode to disk, so a cut
  bag never holds a summary of an episode whose steps or actions it lacks.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Dict, Generic, Iterable, List, NamedTuple, Optional, Tuple, TypeVar


class EpisodeKey(NamedTuple):
    run_id: int
    env_id: int
    episode: int


RECENT_EPISODES = 256   # how far back KeyTracker remembers each episode's last step


class StepKey(NamedTuple):
    episode: int
    step: int


@dataclass
class KeyTracker:
    """Last recorded (episode, step) per (run_id, env_id), with duplicate and gap counts."""

    last: Dict[Tuple[int, int], StepKey] = field(default_factory=dict)
    dropped: int = 0   # entries equal to the last recorded one of their (run, env)
    missed: int = 0    # steps that never arrived (gaps inside a run)
    runs: List[int] = field(default_factory=list)  # run ids in order of first appearance
    # the last step recorded of each recent episode (the newest RECENT_EPISODES per (run, env))
    episode_last: Dict[Tuple[int, int, int], int] = field(default_factory=dict)

    def fresh(self, run_id: int, env_ids: Iterable[int], episodes: Iterable[int],
              steps: Iterable[int]) -> List[int]:
        """Indices of the entries to record (not duplicates); remembers them as the last ones."""
        run_id = int(run_id)
        if run_id not in self.runs:
            self.runs.append(run_id)
        keep = []
        for i, (env_id, episode, step) in enumerate(zip(env_ids, episodes, steps)):
            where = (run_id, int(env_id))
            key = StepKey(int(episode), int(step))
            last = self.last.get(where)
            if last == key:
                self.dropped += 1
                continue
            if last is not None:
                self.missed += missed_between(last, key)
            self.last[where] = key
            episode_key = (run_id, int(env_id), key.episode)
            if episode_key not in self.episode_last:
                self.episode_last.pop((run_id, int(env_id), key.episode - RECENT_EPISODES), None)
            self.episode_last[episode_key] = max(key.step, self.episode_last.get(episode_key, -1))
            keep.append(i)
        return keep

    def last_step(self, run_id: int, env_id: int) -> Optional[StepKey]:
        return self.last.get((int(run_id), int(env_id)))

    def episode_recorded(self, key: EpisodeKey, length: int) -> bool:
        """The episode's last step (step == length) is recorded. (A later episode is not enough:
        the last steps of this one may have been lost on the way.)"""
        return self.episode_last.get((key.run_id, key.env_id, key.episode), -1) >= length


def missed_between(last: StepKey, key: StepKey) -> int:
    """Steps of one (run, env) that must have come between `last` and `key` but were not seen."""
    if key.episode == last.episode:
        return max(0, key.step - (last.step + 1))
    if key.episode > last.episode:
        return key.step  # a new episode starts at step 0: at least its start is missing
    return 0  # an older key (reordered delivery): nothing to say about gaps


Summary = TypeVar("Summary")


class HeldSummaries(Generic[Summary]):
    """EpisodeSummaries waiting for their episode's last step (see the module docstring)."""

    def __init__(self) -> None:
        self._held: Dict[EpisodeKey, Tuple[int, Summary]] = {}

    def __len__(self) -> int:
        return len(self._held)

    def hold(self, key: EpisodeKey, length: int, summary: Summary) -> None:
        self._held[key] = (int(length), summary)

    def release(self, *trackers: KeyTracker) -> List[Summary]:
        """The held summaries whose episode is now recorded in every tracker given (the steps,
        and the actions: the answer to the last step comes on its own topic), in holding order."""
        ready = [k for k, (length, _) in self._held.items()
                 if all(t.episode_recorded(k, length) for t in trackers)]
        return [self._held.pop(k)[1] for k in ready]

    def release_all(self) -> List[Summary]:
        """Everything still held (at shutdown: the steps or actions never came)."""
        out = [summary for _, summary in self._held.values()]
        self._held.clear()
        return out


def missing_parts(key: EpisodeKey, length: int, steps: KeyTracker, actions: KeyTracker) -> str:
    """What the bag lacks of an episode of `length` steps whose summary is held, e.g.
    "steps 1-195, actions 0-195" (an episode has steps 0..length, and an action answers each)."""
    parts = []
    for name, tracker in (("steps", steps), ("actions", actions)):
        first = tracker.episode_last.get((key.run_id, key.env_id, key.episode), -1) + 1
        if first <= length:
            parts.append(f"{name} {first}-{length}" if first < length else f"{name} {length}")
    return ", ".join(parts) or "nothing the recorder can tell"
