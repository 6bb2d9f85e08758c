"""Which entries of an Action message the env node applies: the lockstep rules, pure numpy.

An entry (env_id, episode, step, action) answers the step message of one environment. It is
applied only if it answers that environment's *current* (episode, step); otherwise it is dropped
with one reason, checked in this order:
- "unknown_env": env_id is not one of the node's environments;
- "stale": it answers an earlier episode or step (the env has moved on);
- "future": it names an episode or step the env has not reached (a confused or replayed agent);
- "duplicate" (lockstep only): the environment already has its answer for this step, from an
  earlier message or from an earlier entry of the same message;
- "out_of_range": the action is not one of the environment's actions; an entry answering a
  terminal or truncated step is exempt (its action is ignored: it only lets the env move on).
In realtime mode several valid entries for one environment in one message are all accepted and
the last one is held, as if they had arrived one after the other.
"""
from __future__ import annotations

import numpy as np

ACCEPTED = 0
REASONS = ("unknown_env", "stale", "future", "duplicate", "out_of_range")  # code i + 1


def classify(env_id, episode, step, action, *, current_episode: np.ndarray, current_step: np.ndarray,
             answered: np.ndarray, ending: np.ndarray, num_actions: int, lockstep: bool) -> np.ndarray:
    """Code per entry: ACCEPTED (0) or 1 + the index of its reason in REASONS.

    current_episode, current_step, answered, ending: per environment of the node.
    """
    if len(env_id) == 1:   # the usual message of one environment: the same rules on plain ints
        return np.array([_classify_one(int(env_id[0]), int(episode[0]), int(step[0]), int(action[0]),
                                       current_episode, current_step, answered, ending, num_actions,
                                       lockstep)], dtype=np.int64)
    env_id, episode, step, action = (np.asarray(a, dtype=np.int64) for a in (env_id, episode, step, action))
    num_envs = len(current_episode)
    if _answers_every_step_once(env_id, episode, step, action, current_episode, current_step, answered,
                                ending, num_actions):
        return np.zeros(len(env_id), dtype=np.int64)   # the loop's usual message: all accepted
    known = (env_id >= 0) & (env_id < num_envs)
    index = np.where(known, env_id, 0)
    at_episode, at_step = current_episode[index], current_step[index]
    stale = (episode < at_episode) | ((episode == at_episode) & (step < at_step))
    future = (episode > at_episode) | (step > at_step)
    already = answered[index] if lockstep else np.zeros(len(env_id), dtype=bool)
    out_of_range = ~ending[index] & ((action < 0) | (action >= num_actions))
    codes = np.select([~known, stale, future, already, out_of_range], [1, 2, 3, 4, 5], ACCEPTED)
    if lockstep:
        # Once an entry of a message has answered its environment, the later entries for it
        # that answer the current step are duplicates (even with an invalid action).
        first_answer = np.full(num_envs, len(env_id))
        accepted = np.flatnonzero(codes == ACCEPTED)
        np.minimum.at(first_answer, env_id[accepted], accepted)
        current = known & ~stale & ~future
        later = current & (np.arange(len(env_id)) > first_answer[index])
        codes[later] = 1 + REASONS.index("duplicate")
    return codes


def _answers_every_step_once(env_id, episode, step, action, current_episode, current_step, answered, ending,
                             num_actions: int) -> bool:
    """True if every entry answers the current step of an environment not answered yet, with a
    valid action, and no environment twice: then classify() accepts every entry (a shortcut of
    the rules for the agent's usual answer; any other message goes through them all)."""
    num_envs = len(current_episode)
    if not 0 < len(env_id) <= num_envs or env_id.min() < 0 or env_id.max() >= num_envs:
        return False
    if np.bincount(env_id, minlength=num_envs).max() > 1 or answered[env_id].any():
        return False
    if not ((episode == current_episode[env_id]) & (step == current_step[env_id])).all():
        return False
    return bool((((action >= 0) & (action < num_actions)) | ending[env_id]).all())


def _classify_one(env_id: int, episode: int, step: int, action: int, current_episode, current_step,
                  answered, ending, num_actions: int, lockstep: bool) -> int:
    """classify() of a one-entry message (numpy calls on one element cost more than the rules)."""
    if not 0 <= env_id < len(current_episode):
        return 1
    at_episode, at_step = int(current_episode[env_id]), int(current_step[env_id])
    if episode < at_episode or (episode == at_episode and step < at_step):
        return 2
    if episode > at_episode or step > at_step:
        return 3
    if lockstep and answered[env_id]:
        return 4
    if not ending[env_id] and not 0 <= action < num_actions:
        return 5
    return ACCEPTED


def last_per_env(env_id, accepted: np.ndarray) -> np.ndarray:
    """Indices of the accepted entries, keeping only the last one of each environment."""
    env_id = np.asarray(env_id, dtype=np.int64)
    indices = np.flatnonzero(accepted)
    if len(indices) <= 1:
        return indices
    if len(indices) == len(env_id) and (np.diff(env_id) > 0).all():   # every entry, ids increasing: distinct
        return indices
    reversed_ids = env_id[indices][::-1]
    _, first_from_end = np.unique(reversed_ids, return_index=True)
    return np.sort(indices[::-1][first_from_end])
