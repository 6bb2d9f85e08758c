"""Every environment kind behind rsrl_env_node.env_kinds against gymnasium, and its named parameters.

Comparisons with gymnasium are EXACT (observations, rewards, flags and the physical state bit
for bit): Pendulum repeats gymnasium's arithmetic in numpy, the MuJoCo tasks are gymnasium's own
environments, CartPole/Acrobot go through vector_env (tests/test_env_core.py holds it to
gymnasium) and must give its numbers unchanged.
"""
import math

import gymnasium as gym
import mujoco
import numpy as np
import pytest

from rsrl_common.env_spec import ALL_ENV_KINDS, ALL_ENV_SPECS, ENV_KINDS, MUJOCO_KINDS, env_spec
from rsrl_env_node import make_vector_env
from rsrl_env_node.env_kinds import check_parameter, make_env

CONTINUOUS_KINDS = ("Pendulum", *MUJOCO_KINDS)


def _random_actions(spec, n, rng, dtype=np.float32):
    """Uniform actions 20% beyond the bounds on both sides (so the clipping is exercised too)."""
    low, high = np.array(spec.action_low), np.array(spec.action_high)
    margin = 0.2 * (high - low)
    return rng.uniform(low - margin, high + margin, size=(n, spec.action_size)).astype(dtype)


def _run_against_gym(kind, num_envs, steps, seed, dtype=np.float32, parameters=None, gym_setup=None,
                     max_episode_steps=None):
    """Step make_env(kind) and num_envs gymnasium envs side by side; return episode-end counts."""
    spec = env_spec(kind)
    env = make_env(kind, num_envs, max_episode_steps, seed=seed, parameters=parameters)
    limit = env.max_episode_steps
    gyms = [gym.make(spec.gym_id, max_episode_steps=limit) for _ in range(num_envs)]
    for g in gyms:
        if gym_setup is not None:
            gym_setup(g.unwrapped)
    obs = env.reset()   # the constructor's seed: environment i's stream is reset(seed=seed + i)'s
    for i, g in enumerate(gyms):
        np.testing.assert_array_equal(obs[i], g.reset(seed=seed + i)[0])
    rng = np.random.default_rng(seed)
    counts = {"terminated": 0, "truncated": 0}
    for t in range(steps):
        actions = _random_actions(spec, num_envs, rng, dtype)
        obs, reward, terminated, truncated = env.step(actions)
        for i, g in enumerate(gyms):
            g_obs, g_reward, g_term, g_trunc, _ = g.step(actions[i])
            assert obs.dtype == g_obs.dtype
            np.testing.assert_array_equal(obs[i], g_obs, err_msg=f"{kind} env {i} step {t}")
            assert (reward[i], terminated[i], truncated[i]) == (g_reward, g_term, g_trunc), (kind, i, t)
        done = terminated | truncated
        counts["terminated"] += int(terminated.sum())
        counts["truncated"] += int(truncated.sum())
        if done.any():
            reseed = t == steps // 2   # once mid-run: a fresh seed, then the streams continue
            obs = env.reset(seed=seed + 1000 if reseed else None, mask=done)
            for i in np.flatnonzero(done):
                g_obs = gyms[i].reset(seed=seed + 1000 + i if reseed else None)[0]
                np.testing.assert_array_equal(obs[i], g_obs, err_msg=f"{kind} reset env {i} step {t}")
            assert (env.episode_steps[done] == 0).all()
    return counts


# --- equality with gymnasium -------------------------------------------------------------------
@pytest.mark.parametrize("num_envs", [1, 3])   # 1: the scalar fast path (pendulum.step_one)
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_pendulum_equals_gymnasium(dtype, num_envs):
    counts = _run_against_gym("Pendulum", num_envs, 1500, seed=5, dtype=dtype, max_episode_steps=120)
    assert counts["truncated"] >= 10 * num_envs and counts["terminated"] == 0


def test_pendulum_with_other_m_l_g_equals_gymnasium_with_the_same_attributes():
    parameters = {"m": 1.3, "l": 0.7, "g": 9.81}

    def setup(env):
        env.m, env.l, env.g = parameters["m"], parameters["l"], parameters["g"]

    for num_envs in (1, 2):
        counts = _run_against_gym("Pendulum", num_envs, 1000, seed=9, parameters=parameters, gym_setup=setup,
                                  max_episode_steps=150)
        assert counts["truncated"] >= 6 * num_envs


def test_pendulum_squares_as_gymnasium_does():
    """gymnasium squares scalars (libm pow), which differs from x * x in some values: the run
    above would fail on them, so make sure such values exist and are squared the gymnasium way."""
    from rsrl_env_node.pendulum import scalar_square

    x = np.random.default_rng(0).uniform(-8, 8, 20_000)
    for values in (x, x.astype(np.float32)):
        as_gymnasium = np.array([v**2 for v in values])
        assert (as_gymnasium != values * values).any()
        np.testing.assert_array_equal(scalar_square(values), as_gymnasium)
        assert scalar_square(values).dtype == values.dtype


@pytest.mark.parametrize("kind, steps, max_steps", [
    ("InvertedPendulum", 400, 60), ("InvertedDoublePendulum", 300, 60), ("Hopper", 300, 80)])
def test_mujoco_task_equals_gymnasium(kind, steps, max_steps):
    counts = _run_against_gym(kind, 2, steps, seed=21, max_episode_steps=max_steps)
    assert counts["terminated"] > 0, counts


CLASSIC_SETUPS = [   # what the env node can run CartPole/Acrobot with, besides the other parameters
    {},
    {"seed_every_episode": True},   # the env node's seeding
    {"seed_every_episode": True, "length_convention": "paper", "pole_length": 0.7},
    {"seed_every_episode": True, "length_range": (0.3, 0.9)},   # pole_length_range
]


@pytest.mark.parametrize("kind", ENV_KINDS)
@pytest.mark.parametrize("num_envs", [1, 3])
@pytest.mark.parametrize("setup", CLASSIC_SETUPS, ids=["plain", "episode_seeds", "paper_0.7", "randomised"])
def test_classic_kinds_through_make_env_are_vector_env_bit_for_bit(kind, num_envs, setup):
    """CartPole/Acrobot keep vector_env's numbers (and so gymnasium's) with every other parameter
    nominal, whatever pole_length, its convention, its randomisation and the seeding (the env node
    ran vector_env before it ran make_env)."""
    setup = dict(setup)
    length = setup.pop("pole_length", None)
    parameters = {} if length is None else {"pole_length": length}
    ours = make_env(kind, num_envs, 60, seed=2, parameters=parameters, **setup)
    reference = make_vector_env(kind, num_envs, 60, pole_length=length, seed=2, **setup)
    np.testing.assert_array_equal(ours.reset(), reference.reset())
    rng = np.random.default_rng(1)
    for t in range(1500):
        actions = rng.integers(0, ours.num_actions, size=num_envs)
        for a, b in zip(ours.step(actions), reference.step(actions)):
            np.testing.assert_array_equal(a, b)
        np.testing.assert_array_equal(ours.state, reference.state)
        done = ours.episode_steps >= 60
        if done.any():
            seed = 5 if t == 700 else None   # once: a seeded reset (the env node's Reset service)
            np.testing.assert_array_equal(ours.reset(seed=seed, mask=done), reference.reset(seed=seed, mask=done))
            np.testing.assert_array_equal(ours.pole_length, reference.pole_length)
            np.testing.assert_array_equal(ours.parameter_values()["pole_length"], reference.pole_length)
            if setup.get("seed_every_episode"):
                np.testing.assert_array_equal(ours.episode_seed, reference.episode_seed)


@pytest.mark.parametrize("kind, name, value", [("CartPole", "masspole", 0.3), ("Acrobot", "link_mass_2", 2.0)])
@pytest.mark.parametrize("num_envs", [1, 2])
def test_classic_parameter_set_back_to_nominal_is_vector_env_again(kind, name, value, num_envs):
    """The env node's run: a parameter changed for a while, then set back: from the reset that
    restores it on, every number is vector_env's again (its own constants, not equal copies)."""
    ours = make_env(kind, num_envs, 30, seed=3, seed_every_episode=True)
    reference = make_vector_env(kind, num_envs, 30, seed=3, seed_every_episode=True)
    nominal = ours.spec.parameter(name).nominal
    np.testing.assert_array_equal(ours.reset(), reference.reset())
    ours.set_parameter(name, value)
    diverged = False
    for t in range(200):
        if t == 100:
            ours.set_parameter(name, nominal)
        actions = np.full(num_envs, (t // 3) % 2)
        got, expected = ours.step(actions), reference.step(actions)
        if t > 60 and (ours.parameter_values()[name] == nominal).all():   # restored in every env
            for a, b in zip(got, expected):   # obs, reward, terminated, truncated
                np.testing.assert_array_equal(a, b)
            np.testing.assert_array_equal(ours.state, reference.state)
        diverged |= bool((got[0] != expected[0]).any())
        done = ours.episode_steps >= 30   # the time limit, the same for both
        if done.any():   # the same seed streams: the same initial states again
            np.testing.assert_array_equal(ours.reset(mask=done), reference.reset(mask=done))
    assert diverged and (ours.parameter_values()[name] == nominal).all()

def test_cartpole_masses_force_gravity_equal_gymnasium_with_the_same_attributes():
    parameters = {"masspole": 0.3, "masscart": 1.7, "force_mag": 14.0, "gravity": 11.5}

    def setup(env):
        env.masspole, env.masscart = parameters["masspole"], parameters["masscart"]
        env.total_mass = env.masspole + env.masscart
        env.polemass_length = env.masspole * env.length
        env.force_mag, env.gravity = parameters["force_mag"], parameters["gravity"]

    for num_envs in (1, 2):   # num_envs 1 takes the plain-float fast path
        gyms = [gym.make("CartPole-v1", max_episode_steps=80) for _ in range(num_envs)]
        for g in gyms:
            setup(g.unwrapped)
        env = make_env("CartPole", num_envs, 80, seed=4, parameters=parameters)
        obs = env.reset()
        rng, ends = np.random.default_rng(3), 0
        for i, g in enumerate(gyms):
            np.testing.assert_array_equal(obs[i], g.reset(seed=4 + i)[0])
        for _ in range(1500):
            actions = np.where(rng.random(num_envs) < 0.5, rng.integers(0, 2, num_envs),
                               (obs[:, 2] + 0.5 * obs[:, 3] > 0).astype(np.int64))
            obs, reward, terminated, truncated = env.step(actions)
            for i, g in enumerate(gyms):
                g_obs, g_r, g_te, g_tr, _ = g.step(int(actions[i]))
                np.testing.assert_array_equal(obs[i], g_obs)
                assert (reward[i], terminated[i], truncated[i]) == (g_r, g_te, g_tr)
            done = terminated | truncated
            if done.any():
                ends += int(done.sum())
                obs = env.reset(mask=done)
                for i in np.flatnonzero(done):
                    np.testing.assert_array_equal(obs[i], gyms[i].reset()[0])
        assert ends >= 20


# --- the spec is gymnasium's ------------------------------------------------------------------
@pytest.mark.parametrize("kind", ALL_ENV_KINDS)
def test_spec_matches_gymnasium(kind):
    spec = ALL_ENV_SPECS[kind]
    g = gym.make(spec.gym_id)
    assert g.spec.max_episode_steps == spec.max_episode_steps
    assert g.observation_space.shape == (spec.observation_size,)
    if spec.continuous_actions:
        assert spec.num_actions == 0 and g.action_space.shape == (spec.action_size,)
        np.testing.assert_array_equal(g.action_space.low, spec.action_low)
        np.testing.assert_array_equal(g.action_space.high, spec.action_high)
    else:
        assert g.action_space.n == spec.num_actions and spec.action_size == 1
    env = g.unwrapped
    if kind in MUJOCO_KINDS:
        model = env.model
        assert math.isclose(1.0 / env.dt, spec.physical_rate_hz)
        assert spec.joints == tuple(model.joint(j).name for j in range(model.njnt))
        gear = np.zeros((model.nu, model.njnt))
        gear[np.arange(model.nu), model.actuator_trnid[:, 0]] = model.actuator_gear[:, 0]
        np.testing.assert_array_equal(np.array(spec.action_effort), gear)
        values = make_env(kind, 1).model_values()   # read back from the compiled model
        assert values == spec.nominal_parameters()
    else:
        gym_names = {"masscart": "masscart", "masspole": "masspole", "force_mag": "force_mag",
                     "gravity": "gravity", "pole_length": "length" if kind == "CartPole" else "LINK_LENGTH_1",
                     "link_length_2": "LINK_LENGTH_2", "link_mass_1": "LINK_MASS_1",
                     "link_mass_2": "LINK_MASS_2", "m": "m", "l": "l", "g": "g"}
        for p in spec.parameters:
            assert getattr(env, gym_names[p.name]) == p.nominal, p.name
    for p in spec.parameters:
        low, high = p.valid_range
        assert low <= p.nominal <= high and low < high, p
        assert p.description and p.name in spec.parameter_names
        assert f"nominal {p.nominal:.6g}" in p.summary() and f"[{p.unit or 'dimensionless'}]" in p.summary()
    if spec.length_range is not None:
        assert spec.nominal_length in (spec.parameter("pole_length").nominal if "pole_length" in spec.parameter_names
                                       else spec.parameter("l").nominal,)


def test_env_specs_for_the_nodes_stay_as_they_were():
    assert ENV_KINDS == ("CartPole", "Acrobot")
    assert set(ALL_ENV_KINDS) == {"CartPole", "Acrobot", "Pendulum", *MUJOCO_KINDS}
    for kind in ENV_KINDS:
        spec = ALL_ENV_SPECS[kind]
        assert spec.length_range == spec.parameter("pole_length").valid_range
        assert spec.nominal_length == spec.parameter("pole_length").nominal


# --- named parameters: pending until the next reset --------------------------------------------
PERTURBATIONS = [
    ("CartPole", "masspole", 0.5), ("CartPole", "masscart", 3.0), ("CartPole", "force_mag", 20.0),
    ("CartPole", "gravity", 15.0), ("CartPole", "pole_length", 0.9),
    ("Acrobot", "link_mass_1", 2.0), ("Acrobot", "link_mass_2", 0.5), ("Acrobot", "link_length_2", 1.5),
    ("Acrobot", "pole_length", 1.3),
    ("Pendulum", "m", 2.0), ("Pendulum", "l", 1.5), ("Pendulum", "g", 5.0),
    ("InvertedPendulum", "pole_mass", 7.5), ("InvertedPendulum", "cart_mass", 20.0),
    ("InvertedPendulum", "gravity", 5.0), ("InvertedPendulum", "damping", 4.0),
    ("InvertedPendulum", "friction", 20.0),
    ("InvertedDoublePendulum", "pole2_mass", 8.0), ("InvertedDoublePendulum", "gravity", 12.0),
    ("InvertedDoublePendulum", "damping", 0.5),
    ("Hopper", "torso_mass", 6.0), ("Hopper", "foot_mass", 2.0), ("Hopper", "friction", 0.5),
    ("Hopper", "damping", 5.0), ("Hopper", "gravity", 7.0),
]


def _actions(env, t):
    spec = env.spec
    if not spec.continuous_actions:
        return np.full(env.num_envs, (t // 3) % spec.num_actions)
    low, high = np.array(spec.action_low), np.array(spec.action_high)
    wave = np.sin(0.7 * t + np.arange(spec.action_size))   # a deterministic push back and forth
    return np.tile(low + (high - low) * (0.5 + 0.45 * wave), (env.num_envs, 1))


@pytest.mark.parametrize("kind, name, value", PERTURBATIONS)
def test_parameter_change_waits_for_next_reset(kind, name, value):
    changed, reference = make_env(kind, 3, seed=2), make_env(kind, 3, seed=2)
    nominal = changed.spec.parameter(name).nominal
    np.testing.assert_array_equal(changed.reset(), reference.reset())
    for t in range(12):
        if t == 4:
            changed.set_parameter(name, value, env_ids=[1])
            assert changed.pending_parameter_values()[name].tolist() == [nominal, value, nominal]
        a, b = changed.step(_actions(changed, t)), reference.step(_actions(reference, t))
        for x, y in zip(a, b):
            np.testing.assert_array_equal(x, y)   # mid-episode the physics is untouched
        assert changed.parameter_values()[name].tolist() == [nominal] * 3
    np.testing.assert_array_equal(changed.reset(), reference.reset())   # reset streams untouched
    assert changed.parameter_values()[name].tolist() == [nominal, value, nominal]
    diverged = np.zeros(3, dtype=bool)
    for t in range(12):
        obs_changed, *_ = changed.step(_actions(changed, t))
        obs_reference, *_ = reference.step(_actions(reference, t))
        diverged |= (obs_changed != obs_reference).any(axis=1)
    assert diverged.tolist() == [False, True, False]
    if kind in MUJOCO_KINDS:   # the model itself holds the value
        assert changed.model_values(1)[name] == value and changed.model_values(0)[name] == nominal


def test_mujoco_mass_scales_inertia_and_nominal_restores_the_model_exactly():
    env = make_env("InvertedPendulum", 1, seed=0)
    model = env.envs[0].model
    mass0, inertia0 = model.body_mass.copy(), model.body_inertia.copy()
    pole = model.body("pole").id
    subtree0 = model.body_subtreemass.copy()
    env.set_parameter("pole_mass", 2 * mass0[pole])
    env.reset()
    assert model.body_mass[pole] == 2 * mass0[pole]
    np.testing.assert_allclose(model.body_inertia[pole], 2 * inertia0[pole], rtol=1e-15)
    # mj_setConst ran: the cart's subtree carries the heavier pole
    assert math.isclose(model.body_subtreemass[model.body("cart").id], subtree0[model.body("cart").id] + mass0[pole])
    env.set_parameter("pole_mass", mass0[pole])
    env.reset(seed=3)
    reference = gym.make("InvertedPendulum-v5").unwrapped
    np.testing.assert_array_equal(env.envs[0].reset(seed=3)[0], reference.reset(seed=3)[0])
    for field in ("body_mass", "body_inertia", "body_subtreemass", "dof_invweight0", "body_invweight0"):
        np.testing.assert_array_equal(getattr(model, field), getattr(reference.model, field), err_msg=field)
    rng = np.random.default_rng(0)
    for _ in range(50):
        a = rng.uniform(-3, 3, size=1)
        np.testing.assert_array_equal(env.envs[0].step(a)[0], reference.step(a)[0])
    assert isinstance(reference.model, mujoco.MjModel)


@pytest.mark.parametrize("kind", ALL_ENV_KINDS)
def test_bad_parameter_values_are_refused_with_the_reason_and_change_nothing(kind):
    env = make_env(kind, 2, seed=0)
    spec = env.spec
    for p in spec.parameters:
        low, high = p.valid_range
        bad = [(math.nan, "nan"), (math.inf, "finite"), (-math.inf, "finite"), ("1.0", "number"),
               (None, "number"), (True, "number"), ([1.0], "number"),
               (low - max(1e-3, abs(low)), "outside"), (high * 2 + 1, "outside")]
        for value, word in bad:
            reason = check_parameter(kind, p.name, value)
            assert isinstance(reason, str) and word in reason.lower() and p.name in reason, (p.name, value, reason)
            with pytest.raises(ValueError, match="(?i)" + word):
                env.set_parameter(p.name, value)
            assert env.pending_parameter_values()[p.name].tolist() == [p.nominal] * 2
        for good in (low, high, p.nominal, np.float64(p.nominal)):
            assert check_parameter(kind, p.name, good) is None, (p.name, good)
        if float(int(high)) >= low:
            assert check_parameter(kind, p.name, int(high)) is None   # `ros2 param set` sends integers
    reason = check_parameter(kind, "no_such_parameter", 1.0)
    assert "no physical parameter" in reason and spec.parameter_names[0] in reason
    with pytest.raises(ValueError, match="no physical parameter"):
        env.set_parameter("no_such_parameter", 1.0)
    with pytest.raises(ValueError):
        make_env(kind, 1, parameters={spec.parameter_names[0]: math.nan})


@pytest.mark.parametrize("kind", CONTINUOUS_KINDS)
def test_continuous_step_refuses_bad_actions(kind):
    env = make_env(kind, 2)
    size = env.spec.action_size
    with pytest.raises(RuntimeError):
        env.step(np.zeros((2, size)))
    env.reset(seed=0)
    for bad in (np.zeros((3, size)), np.zeros((2, size + 1)), np.zeros((2, size), dtype=np.int64),
                np.full((2, size), np.nan), np.full((2, size), np.inf)):
        with pytest.raises(ValueError):
            env.step(bad)
    obs, reward, terminated, truncated = env.step(np.zeros((2, size), dtype=np.float32))
    assert obs.shape == (2, env.observation_size) and reward.shape == terminated.shape == truncated.shape == (2,)
    position, velocity = env.joint_state()
    assert position.shape == velocity.shape == (2, len(env.spec.joints))
    with pytest.raises(ValueError):
        make_env(kind, 1, length_range=(0.5, 0.6))


def test_unknown_kind_is_refused():
    with pytest.raises(ValueError, match="unknown environment kind"):
        make_env("Walker2d")
    with pytest.raises(ValueError, match="unknown environment kind"):
        check_parameter("Walker2d", "gravity", 9.81)


@pytest.mark.parametrize("kind", ["Pendulum", "InvertedPendulum", "Hopper"])
def test_seed_every_episode_gives_each_episode_gymnasiums_reset_with_its_seed(kind):
    """The env node's rule (docs/reproducibility.md): episode k of environment i starts from
    gymnasium's reset(seed=episode_seed(seed + i, k)) and continues as gymnasium with the same
    actions; reset(seed=s) restarts the streams at s + i."""
    from rsrl_env_node.vector_env import episode_seed

    spec = ALL_ENV_SPECS[kind]
    env = make_env(kind, 2, max_episode_steps=12, seed=3, seed_every_episode=True)
    gyms = [gym.make(spec.gym_id) for _ in range(2)]
    streams, index = [3, 4], [0, 0]
    obs = env.reset()
    for i in range(2):
        assert int(env.episode_seed[i]) == episode_seed(streams[i], 0) == 3 + i
        np.testing.assert_array_equal(obs[i], gyms[i].reset(seed=int(env.episode_seed[i]))[0])
    rng = np.random.default_rng(1)
    for t in range(70):
        if t == 30:   # a seeded reset of every environment restarts the streams
            obs = env.reset(seed=40)
            streams, index = [40, 41], [0, 0]
            for i in range(2):
                np.testing.assert_array_equal(obs[i], gyms[i].reset(seed=40 + i)[0])
        actions = _random_actions(spec, 2, rng)
        obs, reward, terminated, truncated = env.step(actions)
        for i in range(2):
            g_obs, g_reward, g_terminated, _, _ = gyms[i].step(actions[i])
            np.testing.assert_array_equal(obs[i], g_obs)
            assert (reward[i], terminated[i]) == (g_reward, g_terminated)
        done = terminated | truncated
        if done.any():
            obs = env.reset(mask=done)
            for i in np.flatnonzero(done):
                index[i] += 1
                assert int(env.episode_seed[i]) == episode_seed(streams[i], index[i])
                np.testing.assert_array_equal(obs[i], gyms[i].reset(seed=int(env.episode_seed[i]))[0])
    assert min(index) >= 2   # several episodes of each environment were compared
