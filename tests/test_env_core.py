"""The ROS-free environment core against gymnasium's CartPole-v1 / Acrobot-v1.

Comparisons are EXACT (float32 observations bit for bit, rewards and flags equal): the core
repeats gymnasium's arithmetic in the same order, and on the machines checked numpy's vectorised
sin/cos return the same bits as its scalar calls. Should a CPU's SIMD loops ever differ by an
ulp, these tests are the ones to tell.
"""
import math
import warnings

import gymnasium as gym
import numpy as np
import pytest

from rsrl_env_node import acrobot, cartpole, check_pole_length, make_vector_env, pole_length_range

GYM_IDS = {"CartPole": "CartPole-v1", "Acrobot": "Acrobot-v1"}


def _policy(kind, obs, rng):
    """Mostly sensible, partly random actions [N]: long CartPole episodes that reach the time
    limit, Acrobot swings that reach the goal, and plenty of early failures for both."""
    n = len(obs)
    if kind == "CartPole":
        sensible = (obs[:, 2] + 0.5 * obs[:, 3] > 0).astype(np.int64)  # push under the lean
        explore = 0.6
    else:
        sensible = np.where(obs[:, 5] > 0, 2, 0)  # pump energy: torque along dtheta2
        explore = 0.3  # reaches the goal in ~75..150 steps
    random = rng.integers(0, 3 if kind == "Acrobot" else 2, size=n)
    return np.where(rng.random(n) < explore, random, sensible)


def _run_against_gym(kind, num_envs, total_steps, max_episode_steps, seed, gym_setup=None, **env_kwargs):
    """Step our vector env and num_envs gymnasium envs side by side; return episode-end counts."""
    gyms = [gym.make(GYM_IDS[kind], max_episode_steps=max_episode_steps) for _ in range(num_envs)]
    for g in gyms:
        if gym_setup is not None:
            gym_setup(g.unwrapped)
    vec = make_vector_env(kind, num_envs, max_episode_steps, seed=seed, **env_kwargs)
    obs = vec.reset()
    for i, g in enumerate(gyms):
        np.testing.assert_array_equal(obs[i], g.reset(seed=seed + i)[0])
    rng = np.random.default_rng(seed)
    counts = {"terminated": 0, "truncated": 0, "both": 0}
    for t in range(total_steps // num_envs):
        actions = _policy(kind, obs, rng)
        obs, reward, terminated, truncated = vec.step(actions)
        for i, g in enumerate(gyms):
            g_obs, g_reward, g_term, g_trunc, _ = g.step(int(actions[i]))
            assert obs[i].dtype == g_obs.dtype == np.float32
            np.testing.assert_array_equal(obs[i], g_obs, err_msg=f"{kind} env {i} step {t}")
            assert (reward[i], terminated[i], truncated[i]) == (g_reward, g_term, g_trunc), (kind, i, t)
        done = terminated | truncated
        counts["terminated"] += int(terminated.sum())
        counts["truncated"] += int(truncated.sum())
        counts["both"] += int((terminated & truncated).sum())
        if done.any():
            reseed = t == total_steps // num_envs // 2  # once mid-run: a fresh seed, then continue
            obs = vec.reset(seed=seed + 1000 if reseed else None, mask=done)
            for i in np.flatnonzero(done):
                g_obs = gyms[i].reset(seed=seed + 1000 + i if reseed else None)[0]
                np.testing.assert_array_equal(obs[i], g_obs, err_msg=f"{kind} reset env {i} step {t}")
            assert (vec.episode_steps[done] == 0).all()
    return counts


@pytest.mark.parametrize("kind, max_steps", [("CartPole", 60), ("Acrobot", 120)])
def test_single_env_equals_gymnasium_for_10k_steps(kind, max_steps):
    counts = _run_against_gym(kind, 1, 12_000, max_steps, seed=11)
    # The run must exercise both ways an episode ends, or it proves less than it claims.
    assert counts["terminated"] >= 20 and counts["truncated"] >= 20, counts


@pytest.mark.parametrize("kind, max_steps", [("CartPole", 50), ("Acrobot", 120)])
def test_vector_equals_separate_gymnasium_envs(kind, max_steps):
    counts = _run_against_gym(kind, 7, 7 * 600, max_steps, seed=123)
    assert counts["terminated"] > 0 and counts["truncated"] > 0, counts


@pytest.mark.parametrize("kind", ["CartPole", "Acrobot"])
def test_reset_distribution_equals_gymnasium_for_many_seeds(kind):
    n = 3000
    vec = make_vector_env(kind, n, seed=0)
    obs = vec.reset()
    g = gym.make(GYM_IDS[kind])
    for i in range(n):
        np.testing.assert_array_equal(obs[i], g.reset(seed=i)[0], err_msg=f"seed {i}")
    if kind == "Acrobot":
        # gymnasium's first Acrobot observation takes cos/sin of the float32 state in float32:
        # float64 maths rounded afterwards differs in some draws, and this test must see such.
        as_float64 = acrobot.observation(vec.state)
        assert (as_float64 != obs).any()


def test_default_time_limit_is_gymnasium_registration():
    for kind in GYM_IDS:
        assert make_vector_env(kind).max_episode_steps == gym.spec(GYM_IDS[kind]).max_episode_steps == 500


def test_cartpole_steps_past_termination_like_gymnasium():
    """Undefined in gymnasium but well defined there: reward 0 on terminal steps after the first;
    truncated stays True after the limit (TimeLimit keeps counting)."""
    g = gym.make("CartPole-v1", max_episode_steps=40)
    vec = make_vector_env("CartPole", 1, 40, seed=5)
    np.testing.assert_array_equal(vec.reset()[0], g.reset(seed=5)[0])
    rewards = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for _ in range(60):
            g_obs, g_r, g_te, g_tr, _ = g.step(1)
            obs, r, te, tr = vec.step(np.array([1]))
            np.testing.assert_array_equal(obs[0], g_obs)
            assert (r[0], te[0], tr[0]) == (g_r, g_te, g_tr)
            rewards.append(r[0])
    assert rewards.count(0.0) > 10 and tr[0]


def test_reset_mask_resets_only_masked_envs():
    vec = make_vector_env("Acrobot", 4, seed=0)
    vec.reset()
    for _ in range(5):
        obs, *_ = vec.step(np.array([0, 1, 2, 0]))
    state_before = vec.state.copy()
    new_obs = vec.reset(mask=np.array([False, True, False, False]))
    np.testing.assert_array_equal(new_obs[[0, 2, 3]], obs[[0, 2, 3]])
    np.testing.assert_array_equal(vec.state[[0, 2, 3]], state_before[[0, 2, 3]])
    assert not np.array_equal(vec.state[1], state_before[1])
    assert vec.episode_steps.tolist() == [5, 0, 5, 5]


def test_step_rejects_bad_use():
    vec = make_vector_env("CartPole", 2)
    with pytest.raises(RuntimeError):
        vec.step(np.array([0, 1]))
    vec.reset(seed=0)
    for bad in (np.array([0, 2]), np.array([-1, 0]), np.array([0]), np.array([0.0, 1.0])):
        with pytest.raises(ValueError):
            vec.step(bad)
    with pytest.raises(ValueError):
        make_vector_env("Pendulum")
    with pytest.raises(ValueError):
        make_vector_env("CartPole", length_convention="sloppy")


# --- pole length ------------------------------------------------------------------------------
@pytest.mark.parametrize("kind, new_length", [("CartPole", 0.8), ("Acrobot", 1.3)])
def test_pole_length_change_waits_for_next_reset(kind, new_length):
    changed = make_vector_env(kind, 3, seed=2)
    reference = make_vector_env(kind, 3, seed=2)
    np.testing.assert_array_equal(changed.reset(), reference.reset())
    nominal = changed.nominal_pole_length
    actions = np.array([1, 0, 1])
    for t in range(30):
        if t == 10:
            changed.set_pole_length(new_length, env_ids=[1])
            assert changed.pending_pole_length.tolist() == [nominal, new_length, nominal]
        a, b = changed.step(actions), reference.step(actions)
        for x, y in zip(a, b):
            np.testing.assert_array_equal(x, y)  # mid-episode the physics is untouched
        assert changed.pole_length.tolist() == [nominal] * 3
    np.testing.assert_array_equal(changed.reset(), reference.reset())  # reset stream untouched
    assert changed.pole_length.tolist() == [nominal, new_length, nominal]
    obs_changed, *_ = changed.step(actions)
    obs_reference, *_ = reference.step(actions)
    np.testing.assert_array_equal(obs_changed[[0, 2]], obs_reference[[0, 2]])
    assert not np.array_equal(obs_changed[1], obs_reference[1])
    # A pending value set for all envs, and a constructor length, take effect the same way.
    changed.set_pole_length(new_length)
    changed.reset()
    assert changed.pole_length.tolist() == [new_length] * 3
    assert make_vector_env(kind, 2, pole_length=new_length).pole_length.tolist() == [new_length] * 2


def test_cartpole_conventions_differ_exactly_in_polemass_length():
    lengths = np.array([0.2, 0.5, 0.8, 2.0])
    paper = cartpole.physics_for_length(lengths, "paper")
    consistent = cartpole.physics_for_length(lengths, "consistent")
    np.testing.assert_array_equal(paper["length"], consistent["length"])
    np.testing.assert_array_equal(paper["polemass_length"], np.full(4, 0.05))
    np.testing.assert_array_equal(consistent["polemass_length"], 0.1 * lengths)
    assert paper.keys() == consistent.keys() == {"length", "polemass_length"}
    # Same state, same action: different accelerations only where the lengths differ from nominal.
    state = np.tile([0.01, 0.2, 0.1, -0.3], (4, 1))
    s_paper, _ = cartpole.step(state, np.ones(4, dtype=np.int64), paper)
    s_cons, _ = cartpole.step(state, np.ones(4, dtype=np.int64), consistent)
    assert (s_paper[:, [1, 3]] != s_cons[:, [1, 3]]).tolist() == [[True] * 2, [False] * 2, [True] * 2, [True] * 2]


def _set_cartpole_length_paper(env, length=0.8):
    env.length = length  # what the authors' code does: polemass_length stays 0.05


def _set_cartpole_length_consistent(env, length=0.8):
    env.length = length
    env.polemass_length = env.masspole * length


@pytest.mark.parametrize(
    "convention, gym_setup",
    [("paper", _set_cartpole_length_paper), ("consistent", _set_cartpole_length_consistent)],
)
def test_cartpole_perturbed_equals_gymnasium_with_same_edit(convention, gym_setup):
    counts = _run_against_gym(
        "CartPole", 2, 4000, 100, seed=31, gym_setup=gym_setup, pole_length=0.8, length_convention=convention
    )
    assert counts["terminated"] > 0


def test_cartpole_paper_and_consistent_trajectories_differ():
    runs = []
    for convention in ("paper", "consistent"):
        vec = make_vector_env("CartPole", 1, pole_length=0.3, length_convention=convention, seed=4)
        vec.reset()
        runs.append(np.stack([vec.step(np.array([t % 2]))[0][0] for t in range(20)]))
    assert not np.array_equal(runs[0], runs[1])


def test_acrobot_paper_length_equals_gymnasium_with_link_length_1():
    def setup(env):
        env.LINK_LENGTH_1 = 1.3

    counts = _run_against_gym("Acrobot", 2, 3000, 120, seed=8, gym_setup=setup, pole_length=1.3, length_convention="paper")
    assert counts["terminated"] > 0 and counts["truncated"] > 0


def test_acrobot_length_changes_the_dynamics():
    consistent = acrobot.physics_for_length(np.array([1.0, 1.3]), "consistent")
    np.testing.assert_array_equal(consistent["link_com_pos_1"], [0.5, 0.65])
    np.testing.assert_allclose(consistent["link_moi_1"], [1.0, 1.69], rtol=1e-15)
    assert consistent["link_moi_1"][0] == acrobot.LINK_MOI  # nominal stays gymnasium's exactly
    paper = acrobot.physics_for_length(np.array([1.3]), "paper")
    assert (paper["link_com_pos_1"][0], paper["link_moi_1"][0]) == (0.5, 1.0)

    finals = {}
    for label, length, convention in [
        ("nominal", 1.0, "consistent"),
        ("paper", 1.3, "paper"),
        ("consistent", 1.3, "consistent"),
    ]:
        vec = make_vector_env("Acrobot", 1, pole_length=length, length_convention=convention, seed=9)
        vec.reset()
        for t in range(15):
            obs, *_ = vec.step(np.array([2 if t % 6 < 3 else 0]))
        finals[label] = obs[0]
    assert not np.allclose(finals["nominal"], finals["paper"], atol=1e-3)
    assert not np.allclose(finals["nominal"], finals["consistent"], atol=1e-3)
    assert not np.allclose(finals["paper"], finals["consistent"], atol=1e-3)


@pytest.mark.parametrize("kind", ["CartPole", "Acrobot"])
def test_pole_length_validation(kind):
    lo, hi = pole_length_range(kind)
    assert 0 < lo < make_vector_env(kind).nominal_pole_length < hi
    bad = [
        (float("nan"), "nan"),
        (float("inf"), "finite"),
        (-float("inf"), "finite"),
        (0, "positive"),
        (0.0, "positive"),
        (-0.5, "positive"),
        (lo / 2, "outside"),
        (hi * 2, "outside"),
        ("0.5", "number"),
        (None, "number"),
        (True, "number"),
        ([0.5], "number"),
        (np.float64("nan"), "nan"),
    ]
    for value, word in bad:
        reason = check_pole_length(kind, value)
        assert isinstance(reason, str) and word in reason.lower(), (value, reason)
        vec = make_vector_env(kind)
        with pytest.raises(ValueError, match="(?i)" + word):
            vec.set_pole_length(value)
        assert vec.pending_pole_length.tolist() == [vec.nominal_pole_length]
    for good in (1, lo, hi, np.float64(1.0), np.int64(1), 0.7):
        assert check_pole_length(kind, good) is None, good
    vec = make_vector_env(kind, 2)
    vec.set_pole_length(1, env_ids=[0])  # `ros2 param set ... 1` sends an integer
    vec.reset(seed=0)
    assert vec.pole_length.tolist() == [1.0, vec.nominal_pole_length]
    assert vec.pole_length.dtype == np.float64
    with pytest.raises(ValueError):
        make_vector_env(kind, pole_length=math.nan)


@pytest.mark.parametrize("kind, low, high", [("CartPole", 0.2, 0.8), ("Acrobot", 0.7, 1.3)])
def test_length_randomisation_in_range_reproducible_and_off_the_reset_stream(kind, low, high):
    def lengths_and_obs(seed, length_range):
        vec = make_vector_env(kind, 16, seed=seed, length_range=length_range)
        lengths, observations = [], []
        for _ in range(25):
            observations.append(vec.reset())
            lengths.append(vec.pole_length)
        return np.array(lengths), np.array(observations)

    lengths, obs = lengths_and_obs(3, (low, high))
    assert lengths.min() >= low and lengths.max() <= high
    assert lengths.max() - lengths.min() > 0.8 * (high - low)  # actually spread over the range
    assert len(np.unique(lengths)) == lengths.size
    again, obs_again = lengths_and_obs(3, (low, high))
    np.testing.assert_array_equal(lengths, again)
    np.testing.assert_array_equal(obs, obs_again)
    other, _ = lengths_and_obs(4, (low, high))
    assert not np.array_equal(lengths, other)
    _, obs_fixed = lengths_and_obs(3, None)
    np.testing.assert_array_equal(obs, obs_fixed)  # randomising leaves the reset draws alone
    # Env i's lengths depend on its own seed only (a vector of one with seed 3+5 gives env 5's).
    single = make_vector_env(kind, 1, seed=8, length_range=(low, high))
    single_lengths = []
    for _ in range(25):
        single.reset()
        single_lengths.append(single.pole_length[0])
    assert single_lengths == lengths[:, 5].tolist()

    vec = make_vector_env(kind, 2, seed=0, length_range=(low, high))
    vec.reset()
    vec.set_length_randomization(None)
    vec.set_pole_length(high)
    assert vec.pole_length.tolist() != [high, high]
    vec.reset()
    assert vec.pole_length.tolist() == [high, high]
    with pytest.raises(ValueError):
        vec.set_length_randomization((high, low))
    with pytest.raises(ValueError):
        vec.set_length_randomization((low, 100.0))


@pytest.mark.parametrize("convention", ["consistent", "paper"])
def test_one_environment_fast_path_equals_the_vectorised_step(convention):
    """num_envs 1 steps on plain floats (cartpole.step_one); environment 0 of a vector env with
    the same seed must see the same numbers bit for bit, at pole lengths far from nominal too."""
    one = make_vector_env("CartPole", 1, 80, length_convention=convention, seed=4)
    two = make_vector_env("CartPole", 2, 80, length_convention=convention, seed=4)
    rng = np.random.default_rng(0)
    obs1, obs2 = one.reset(), two.reset()
    ends = 0
    for _ in range(5000):
        np.testing.assert_array_equal(obs1[0], obs2[0])
        a = rng.integers(0, 2, size=2)
        obs1, r1, te1, tr1 = one.step(a[:1])
        obs2, r2, te2, tr2 = two.step(a)
        assert (r1[0], te1[0], tr1[0]) == (r2[0], te2[0], tr2[0])
        assert r1.dtype == r2.dtype and obs1.dtype == obs2.dtype and te1.dtype == te2.dtype
        np.testing.assert_array_equal(one.state[0], two.state[0])
        done2 = te2 | tr2
        if done2.any():
            length = float(rng.uniform(0.1, 3.0))
            if done2[0]:
                ends += 1
                one.set_pole_length(length)
                two.set_pole_length(length, env_ids=[0])
                obs1 = one.reset(mask=done2[:1])
            obs2 = two.reset(mask=done2)
    assert ends >= 50   # many episodes, each at another length


@pytest.mark.parametrize("kind", ["CartPole", "Acrobot"])
def test_every_episode_is_gymnasium_reset_with_its_episode_seed(kind):
    """seed_every_episode (the env node's mode): episode k of environment i is gymnasium's
    reset(seed=episode_seed(seed + i, k)), steps included; a seeded reset restarts the streams;
    an environment's episodes do not depend on how many episodes the others played."""
    from rsrl_env_node.vector_env import episode_seed

    vec = make_vector_env(kind, 3, 30, seed=40, seed_every_episode=True)
    obs = vec.reset()
    index = [0, 0, 0]
    rng = np.random.default_rng(0)
    checked = 0
    for _ in range(400):
        for i in range(3):
            assert int(vec.episode_seed[i]) == episode_seed(40 + i, index[i])
        actions = rng.integers(0, vec.num_actions, 3)
        first_steps = {}   # env at step 0 -> gymnasium's observation after its first step
        for i in np.flatnonzero(vec.episode_steps == 0):
            g = gym.make(GYM_IDS[kind])
            np.testing.assert_array_equal(obs[i], g.reset(seed=int(vec.episode_seed[i]))[0])
            first_steps[i] = g.step(int(actions[i]))[0]
            checked += 1
        obs, _, terminated, truncated = vec.step(actions)
        for i, g_obs in first_steps.items():
            np.testing.assert_array_equal(obs[i], g_obs)
        done = terminated | truncated
        if done.any():
            obs = vec.reset(mask=done)
            for i in np.flatnonzero(done):
                index[i] += 1
    assert checked > 20
    obs = vec.reset(seed=7, mask=np.array([False, True, False]))
    # a seeded reset is gymnasium's seeded reset: the first episode's seed is the stream seed itself
    assert int(vec.episode_seed[1]) == episode_seed(8, 0) == 8
    np.testing.assert_array_equal(obs[1], gym.make(GYM_IDS[kind]).reset(seed=8)[0])
    assert len({episode_seed(8, k) for k in range(100)}) == 100
    # one environment alone with the same stream seed plays the same episodes
    alone = make_vector_env(kind, 1, 30, seed=41, seed_every_episode=True)
    alone.reset()
    assert int(alone.episode_seed[0]) == episode_seed(41, 0)
