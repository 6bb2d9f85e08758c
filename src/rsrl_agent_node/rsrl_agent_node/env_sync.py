"""Where each environment's episode stands from the agent's side: the per-entry rules of the protocol.

For one environment, after answering (e, t) the agent expects (e, t + 1), or (e + 1, 0) after a
terminated/truncated entry (protocol.py's docstring has the whole protocol). An entry is then
  'duplicate'  -- the entry answered last, again (the env's resend): the same answer again;
  'start'      -- a step 0 (reason RESTART in the middle of an episode, EPISODE_JUMP when
                  another episode than the expected one starts);
  'next'       -- the expected step;
  'unexpected' -- anything else, with a reason (old or future episode, a gap, a stale step, or
                  a mid-episode entry while waiting for a step 0).
EnvSync applies the rules to one environment, entry by entry (training, one environment);
EnvSyncTable applies the same rules to every environment of a message at once, on arrays with one
row per environment (eval mode), and also sums each row's episode return; RowSync is EnvSync on
one row of the table (eval mode's one-environment messages).
tests/test_env_sync.py holds the table to EnvSync and EpisodeAccumulator on random entry streams.
"""
from __future__ import annotations

from typing import Any, Dict, Optional, Tuple

import numpy as np

# reasons an entry is counted for, per entry
DUPLICATE = "duplicate"            # the env's resend of the entry answered last
RESTART = "restart"                # step 0 in the middle of an episode (env reset / restarted)
EPISODE_JUMP = "episode_jump"      # a new episode with another id than expected (between episodes)
OLD_EPISODE = "old_episode"        # an entry of an episode before the current one
FUTURE_EPISODE = "future_episode"  # an entry of a later episode that did not start at step 0
GAP = "gap"                        # steps missing within the current episode
STALE_STEP = "stale_step"          # an older step of the current episode (not the last answered)
UNSYNCHRONISED = "unsynchronised"  # mid-episode entry while waiting for a step 0


class EnvSync:
    """The rules for one environment, entry by entry."""

    def __init__(self) -> None:
        self.expected: Optional[Tuple[int, int]] = None   # None: waiting for a step 0
        self.last: Optional[Tuple[int, int, Any]] = None  # (episode, step, action) answered last
        self.in_episode = False                           # an episode is being played from step 0

    def classify(self, e: int, t: int) -> Tuple[str, Optional[str]]:
        """('duplicate'|'next'|'start'|'unexpected', reason or None)."""
        if self.last is not None and (e, t) == self.last[:2]:
            return "duplicate", DUPLICATE
        if self.expected is not None and (e, t) == self.expected:
            return ("start" if t == 0 else "next"), None
        if t == 0:
            if self.in_episode:
                return "start", RESTART
            return "start", (EPISODE_JUMP if self.expected is not None else None)
        if self.expected is None:
            return "unexpected", UNSYNCHRONISED
        exp_e, exp_t = self.expected
        if e < exp_e:
            return "unexpected", OLD_EPISODE
        if e > exp_e:
            return "unexpected", FUTURE_EPISODE
        return "unexpected", (GAP if t > exp_t else STALE_STEP)

    def answered(self, e: int, t: int, action, done: bool, synced: bool) -> None:
        """action: an int, or a continuous action's row (kept as a copy, for a resend)."""
        self.last = (e, t, int(action) if np.ndim(action) == 0 else np.array(action))
        if not synced:
            self.expected, self.in_episode = None, False
        elif done:
            self.expected, self.in_episode = (e + 1, 0), False
        else:
            self.expected, self.in_episode = (e, t + 1), True

    def desync(self) -> None:
        self.expected, self.in_episode = None, False


class RowSync(EnvSync):
    """EnvSync whose state is one row of an EnvSyncTable: the same rules, entry by entry, on the
    table's storage (eval mode answers one-environment messages so; numpy on arrays of one
    element would cost more than the rules)."""

    def __init__(self, table: EnvSyncTable, row: int):   # no EnvSync.__init__: the row is the state
        self.table, self.row = table, row

    @property
    def expected(self) -> Optional[Tuple[int, int]]:
        t, r = self.table, self.row
        return (int(t.expected_episode[r]), int(t.expected_step[r])) if t.has_expected[r] else None

    @expected.setter
    def expected(self, value: Optional[Tuple[int, int]]) -> None:
        t, r = self.table, self.row
        t.has_expected[r] = value is not None
        if value is not None:
            t.expected_episode[r], t.expected_step[r] = value

    @property
    def last(self) -> Optional[Tuple[int, int, Any]]:
        t, r = self.table, self.row
        if not t.has_last[r]:
            return None
        action = t.last_action[r]   # an int, or a continuous action's row (a copy)
        return int(t.last_episode[r]), int(t.last_step[r]), (int(action) if action.ndim == 0 else action.copy())

    @last.setter
    def last(self, value: Optional[Tuple[int, int, Any]]) -> None:
        t, r = self.table, self.row
        t.has_last[r] = value is not None
        if value is not None:
            t.last_episode[r], t.last_step[r], t.last_action[r] = value

    @property
    def in_episode(self) -> bool:
        return bool(self.table.in_episode[self.row])

    @in_episode.setter
    def in_episode(self, value: bool) -> None:
        self.table.in_episode[self.row] = value


class RowMap:
    """Row numbers for environment ids, in order of first appearance."""

    def __init__(self) -> None:
        self.row_of: Dict[int, int] = {}
        self._last_ids: Optional[bytes] = None   # the ids of the last call and their rows
        self._last_rows = np.zeros(0, dtype=np.int64)

    def __len__(self) -> int:
        return len(self.row_of)

    def rows(self, env_ids) -> np.ndarray:
        """Row per id (int64 [n]), new rows for ids not seen before."""
        env_ids = np.asarray(env_ids, dtype=np.int64)
        key = env_ids.tobytes()
        if key == self._last_ids:   # the env node sends the same ids in every message
            return self._last_rows
        rows = [self.row_of.setdefault(i, len(self.row_of)) for i in env_ids.tolist()]
        self._last_ids, self._last_rows = key, np.array(rows, dtype=np.int64)
        return self._last_rows


# EnvSyncTable.classify's kinds and reasons, as codes
DUPLICATE_KIND, START, NEXT, UNEXPECTED = 0, 1, 2, 3
NO_REASON = 0
REASONS = (None, DUPLICATE, RESTART, EPISODE_JUMP, OLD_EPISODE, FUTURE_EPISODE, GAP, STALE_STEP, UNSYNCHRONISED)
_CODE = {reason: code for code, reason in enumerate(REASONS)}


class EnvSyncTable:
    """EnvSync for many environments: row r holds environment `ids[r]`'s EnvSync state, plus the
    sums of its episode so far (EpisodeAccumulator's: return, discounted return, length)."""

    # one entry per row: EnvSync's state ...
    has_last: np.ndarray
    last_episode: np.ndarray
    last_step: np.ndarray
    last_action: np.ndarray
    has_expected: np.ndarray
    expected_episode: np.ndarray
    expected_step: np.ndarray
    in_episode: np.ndarray
    # ... and EpisodeAccumulator's sums
    total: np.ndarray
    discounted: np.ndarray
    discount: np.ndarray
    length: np.ndarray
    pole_length: np.ndarray

    def __init__(self, gamma: float, action_shape=(), action_dtype=np.int64):
        self.gamma = float(gamma)
        self.action_shape, self.action_dtype = tuple(action_shape), action_dtype   # continuous: (d,), float64
        self.row_map = RowMap()
        self._grow(0)

    def _grow(self, capacity: int) -> None:
        fields = {   # name: (dtype, value of a fresh row)
            "has_last": (bool, False), "last_episode": (np.int64, 0), "last_step": (np.int64, 0),
            "last_action": (self.action_dtype, 0),
            "has_expected": (bool, False), "expected_episode": (np.int64, 0), "expected_step": (np.int64, 0),
            "in_episode": (bool, False),
            "total": (np.float64, 0.0), "discounted": (np.float64, 0.0), "discount": (np.float64, 1.0),
            "length": (np.int64, 0), "pole_length": (np.float64, np.nan)}
        for name, (dtype, fill) in fields.items():
            new = np.full((capacity,) + (self.action_shape if name == "last_action" else ()), fill, dtype=dtype)
            old = getattr(self, name, None)
            if old is not None:
                new[:len(old)] = old
            setattr(self, name, new)

    def rows(self, env_ids: np.ndarray) -> np.ndarray:
        """Row per entry (int64 [n]); an id seen for the first time gets a fresh row (waiting for a step 0)."""
        rows = self.row_map.rows(env_ids)
        if len(self.row_map) > len(self.has_last):
            self._grow(max(2 * len(self.row_map), 16))
        return rows

    def classify(self, rows: np.ndarray, e: np.ndarray, t: np.ndarray) -> Tuple[np.ndarray, Optional[np.ndarray]]:
        """EnvSync.classify per entry: (kind codes int64 [n], reason codes int64 [n] or None when
        every entry is the expected one -- the loop's usual message, which needs no more work)."""
        has_expected, expected_e, expected_t = self.has_expected[rows], self.expected_episode[rows], self.expected_step[rows]
        expected = has_expected & (e == expected_e) & (t == expected_t)   # never also a duplicate
        step0 = t == 0
        if expected.all():
            return np.where(step0, START, NEXT), None
        duplicate = self.has_last[rows] & (e == self.last_episode[rows]) & (t == self.last_step[rows])
        other_start = ~duplicate & ~expected & step0
        unexpected = ~duplicate & ~expected & ~step0
        kind = np.where(duplicate, DUPLICATE_KIND, np.where(unexpected, UNEXPECTED, np.where(step0, START, NEXT)))
        # the reasons in EnvSync.classify's order of tests, the first that holds
        tests = ((duplicate, DUPLICATE),
                 (other_start & self.in_episode[rows], RESTART), (other_start & has_expected, EPISODE_JUMP),
                 (unexpected & ~has_expected, UNSYNCHRONISED), (unexpected & (e < expected_e), OLD_EPISODE),
                 (unexpected & (e > expected_e), FUTURE_EPISODE), (unexpected & (t > expected_t), GAP),
                 (unexpected, STALE_STEP))
        reason = np.full(len(rows), NO_REASON)
        for holds, name in reversed(tests):   # the earlier test overwrites the later
            reason[holds] = _CODE[name]
        return kind, reason

    def start_episodes(self, rows, pole_length) -> None:
        """EpisodeAccumulator.start per row (rows: an index array, or one row as an int)."""
        self.pole_length[rows] = pole_length
        self.total[rows] = self.discounted[rows] = 0.0
        self.discount[rows] = 1.0
        self.length[rows] = 0

    def add_rewards(self, rows, reward) -> None:
        """EpisodeAccumulator.add per row (float64 elementwise: the same roundings)."""
        self.total[rows] += reward
        self.discounted[rows] += self.discount[rows] * reward
        self.discount[rows] *= self.gamma
        self.length[rows] += 1

    def answered(self, rows, e, t, action, done, synced) -> None:
        """EnvSync.answered per entry (distinct rows)."""
        self.has_last[rows] = True
        self.last_episode[rows], self.last_step[rows], self.last_action[rows] = e, t, action
        self.has_expected[rows] = synced
        self.expected_episode[rows] = np.where(done, e + 1, e)
        self.expected_step[rows] = np.where(done, 0, t + 1)
        self.in_episode[rows] = synced & ~done

    def desync(self) -> None:
        """EnvSync.desync of every environment (mode switch): wait for a step 0."""
        self.has_expected[:] = False
        self.in_episode[:] = False
