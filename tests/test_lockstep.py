"""The env node's lockstep rules (rsrl_env_node.lockstep) against a literal per-entry reading
of them, on hand-made cases and on many random messages. Pure numpy: no ROS."""
import numpy as np
import pytest

from rsrl_env_node import lockstep


def reference(entries, episode, step, answered, ending, num_actions, is_lockstep):
    """The rules read one entry at a time, in message order (what the node used to loop over)."""
    answered = answered.copy()
    held = {}
    codes = []
    for env_id, ep, st, action in entries:
        if not 0 <= env_id < len(episode):
            reason = "unknown_env"
        elif ep < episode[env_id] or (ep == episode[env_id] and st < step[env_id]):
            reason = "stale"
        elif ep > episode[env_id] or st > step[env_id]:
            reason = "future"
        elif is_lockstep and answered[env_id]:
            reason = "duplicate"
        elif not ending[env_id] and not 0 <= action < num_actions:
            reason = "out_of_range"
        else:
            reason = None
            answered[env_id] = True
            held[env_id] = action
        codes.append(0 if reason is None else 1 + lockstep.REASONS.index(reason))
    return codes, held


def apply(entries, episode, step, answered, ending, num_actions, is_lockstep):
    env_id, ep, st, action = (np.array([e[i] for e in entries], dtype=np.int64).reshape(-1) for i in range(4))
    codes = lockstep.classify(env_id, ep, st, action, current_episode=episode, current_step=step,
                              answered=answered, ending=ending, num_actions=num_actions,
                              lockstep=is_lockstep)
    kept = lockstep.last_per_env(env_id, codes == lockstep.ACCEPTED)
    assert len(set(env_id[kept].tolist())) == len(kept)   # one entry kept per environment
    return codes.tolist(), dict(zip(env_id[kept].tolist(), action[kept].tolist()))


def code(reason):
    return 1 + lockstep.REASONS.index(reason)


def test_each_rule_on_a_hand_made_message():
    episode, step = np.array([3, 5]), np.array([10, 0])
    answered, ending = np.array([False, False]), np.array([False, True])
    entries = [(0, 3, 10, 1),    # the answer env 0 waits for
               (0, 3, 10, 0),    # the same step again: duplicate
               (1, 5, 0, 7),     # out-of-range action, but env 1's step is terminal: accepted
               (2, 0, 0, 0),     # no env 2
               (0, 3, 9, 0),     # an earlier step: stale
               (1, 6, 0, 0),     # an episode not reached: future
               ]
    codes, held = apply(entries, episode, step, answered, ending, 2, True)
    assert codes == [0, code("duplicate"), 0, code("unknown_env"), code("stale"), code("future")]
    assert held == {0: 1, 1: 7}
    codes, _ = apply([(0, 3, 10, 2)], episode, step, answered, ending, 2, True)
    assert codes == [code("out_of_range")]
    codes, _ = apply([(0, 3, 10, 1)], episode, step, np.array([True, False]), ending, 2, True)
    assert codes == [code("duplicate")]   # answered by an earlier message


@pytest.mark.parametrize("is_lockstep", [True, False])
def test_an_empty_message_changes_nothing(is_lockstep):
    codes, held = apply([], np.array([0, 1]), np.array([3, 0]), np.array([False, True]), np.array([False, False]),
                        2, is_lockstep)
    assert codes == [] and held == {}


def test_realtime_holds_the_last_of_several_valid_answers():
    episode, step = np.array([0]), np.array([4])
    none = np.array([False])
    codes, held = apply([(0, 0, 4, 1), (0, 0, 4, 0)], episode, step, np.array([True]), none, 2, False)
    assert codes == [0, 0] and held == {0: 0}


@pytest.mark.parametrize("is_lockstep", [True, False])
def test_equals_the_per_entry_reading_on_random_messages(is_lockstep):
    rng = np.random.default_rng(7)
    for _ in range(3000):
        n = int(rng.integers(1, 5))
        episode, step = rng.integers(0, 3, n), rng.integers(0, 3, n)
        answered, ending = rng.random(n) < 0.3, rng.random(n) < 0.3
        entries = [(int(rng.integers(-1, n + 1)), int(rng.integers(0, 3)), int(rng.integers(0, 3)),
                    int(rng.integers(-1, 4))) for _ in range(int(rng.integers(1, 7)))]
        # half the time, answer every environment's current step (the usual message, which
        # classify() checks in one go), in some order, now and then with one entry more or an
        # action out of range, and often before any environment is answered
        if rng.random() < 0.5:
            usual = [(i, int(episode[i]), int(step[i]), int(rng.integers(-1, 3) if rng.random() < 0.2 else
                                                             rng.integers(0, 2))) for i in range(n)]
            if n >= 2 and rng.random() < 0.2:   # one environment answered twice, another not at all
                usual[1] = usual[0][:3] + (int(rng.integers(0, 2)),)
            order = rng.permutation(n) if rng.random() < 0.3 else range(n)
            entries = [usual[i] for i in order] + (entries[:1] if rng.random() < 0.3 else [])
            if rng.random() < 0.6:
                answered = np.zeros(n, dtype=bool)
        args = (episode, step, answered, ending, 2, is_lockstep)
        assert apply(entries, *args) == reference(entries, *args), entries


@pytest.mark.parametrize("is_lockstep", [True, False])
def test_one_entry_messages_follow_the_same_rules(is_lockstep):
    """classify() reads a one-entry message on plain ints; the rules must not differ."""
    rng = np.random.default_rng(11)
    seen = set()
    for _ in range(3000):
        n = int(rng.integers(1, 4))
        episode, step = rng.integers(0, 3, n), rng.integers(0, 3, n)
        answered, ending = rng.random(n) < 0.3, rng.random(n) < 0.3
        i = int(rng.integers(-1, n + 1))
        if rng.random() < 0.5 and 0 <= i < n:   # often the current step, with any action
            entry = (i, int(episode[i]), int(step[i]), int(rng.integers(-1, 4)))
        else:
            entry = (i, int(rng.integers(0, 3)), int(rng.integers(0, 3)), int(rng.integers(-1, 4)))
        args = (episode, step, answered, ending, 2, is_lockstep)
        got = apply([entry], *args)
        assert got == reference([entry], *args), entry
        seen.add(got[0][0])
    assert seen == set(range(len(lockstep.REASONS) + 1)) - ({4} if not is_lockstep else set())
