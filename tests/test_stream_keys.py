"""The evaluator's duplicate / gap / held-summary logic (stream_keys), without ROS."""
from rsrl_eval_node.stream_keys import EpisodeKey, HeldSummaries, KeyTracker, StepKey, missed_between, missing_parts

RUN_A, RUN_B = 0x1234_5678_9ABC_DEF0, 0xFEDC_BA98_7654_3210


def test_a_republished_entry_is_dropped_and_counted_per_env():
    keys = KeyTracker()
    assert keys.fresh(RUN_A, [0, 1], [0, 0], [0, 0]) == [0, 1]
    assert keys.fresh(RUN_A, [0, 1], [0, 0], [1, 0]) == [0]        # env 1 resent step 0
    assert keys.fresh(RUN_A, [0, 1], [0, 0], [1, 1]) == [1]        # env 0 resent step 1
    assert (keys.dropped, keys.missed) == (2, 0)
    assert keys.last_step(RUN_A, 0) == StepKey(0, 1) and keys.last_step(RUN_A, 1) == StepKey(0, 1)


def test_gaps_inside_a_run_are_counted():
    keys = KeyTracker()
    keys.fresh(RUN_A, [0], [0], [0])
    keys.fresh(RUN_A, [0], [0], [4])        # steps 1..3 never came
    assert keys.missed == 3
    keys.fresh(RUN_A, [0], [1], [2])        # next episode seen from step 2: steps 0, 1 missing
    assert keys.missed == 5
    keys.fresh(RUN_A, [0], [0], [9])        # an older key (reordered): no gap claimed
    assert keys.missed == 5 and keys.dropped == 0


def test_a_new_run_restarting_the_counters_is_neither_a_duplicate_nor_a_gap():
    keys = KeyTracker()
    for step in range(3):
        keys.fresh(RUN_A, [0], [0], [step])
    # the env node restarted: episode 0 step 2 again, under a new run id, joined late (step 2)
    assert keys.fresh(RUN_B, [0], [0], [2]) == [0]
    assert keys.fresh(RUN_B, [0], [0], [2]) == []            # but a resend within it is a duplicate
    assert (keys.dropped, keys.missed, keys.runs) == (1, 0, [RUN_A, RUN_B])
    # without run ids (both 0) the same sequence would have been taken for a duplicate
    old = KeyTracker()
    for step in range(3):
        old.fresh(0, [0], [0], [step])
    assert old.fresh(0, [0], [0], [2]) == [] and old.dropped == 1


def test_missed_between():
    assert missed_between(StepKey(3, 5), StepKey(3, 6)) == 0
    assert missed_between(StepKey(3, 5), StepKey(3, 9)) == 3
    assert missed_between(StepKey(3, 5), StepKey(4, 0)) == 0
    assert missed_between(StepKey(3, 5), StepKey(5, 7)) == 7
    assert missed_between(StepKey(3, 5), StepKey(2, 7)) == 0


def test_a_summary_is_held_until_its_episodes_last_step_is_recorded():
    keys, held = KeyTracker(), HeldSummaries()
    keys.fresh(RUN_A, [0], [0], [0])
    keys.fresh(RUN_A, [0], [0], [1])
    first, second = EpisodeKey(RUN_A, 0, 0), EpisodeKey(RUN_A, 0, 1)
    assert not keys.episode_recorded(first, length=3)
    held.hold(first, 3, "summary 0")
    held.hold(second, 1, "summary 1")
    held.hold(EpisodeKey(RUN_B, 0, 0), 1, "other run")   # the same (env, episode) in another run
    assert held.release(keys) == [] and len(held) == 3
    keys.fresh(RUN_A, [0], [0], [3])                      # the last step of episode 0
    assert held.release(keys) == ["summary 0"]
    keys.fresh(RUN_A, [0], [2], [0])                      # a later episode: episode 1 is over,
    assert held.release(keys) == []                       # but none of its steps is in the bag
    assert missing_parts(second, 1, keys, KeyTracker()) == "steps 0-1, actions 0-1"
    assert missing_parts(first, 3, keys, keys) == "nothing the recorder can tell"
    assert held.release_all() == ["summary 1", "other run"] and len(held) == 0


def test_a_summary_also_waits_for_the_answer_to_the_last_step():
    steps, actions, held = KeyTracker(), KeyTracker(), HeldSummaries()
    for t in range(3):
        steps.fresh(RUN_A, [0], [0], [t])
    for t in range(2):
        actions.fresh(RUN_A, [0], [0], [t])
    assert steps.episode_recorded(EpisodeKey(RUN_A, 0, 0), 2)   # the steps alone are complete,
    held.hold(EpisodeKey(RUN_A, 0, 0), 2, "summary")
    assert held.release(steps, actions) == []                  # but the answer to step 2 is missing
    actions.fresh(RUN_A, [0], [0], [2])
    assert held.release(steps, actions) == ["summary"]
