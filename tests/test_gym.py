"""rsrl_gym: the env node as a Gymnasium environment (registration, the checkers, the same numbers as
gymnasium's own CartPole/Acrobot, the vector form, and clear errors when the env node is gone)."""
from __future__ import annotations

import os
import signal
import time

import gymnasium as gym
import numpy as np
import pytest
from ros_support import start_node, wait_for

from rsrl_gym import EnvNodeError  # importing rsrl_gym registers rsrl/CartPole-v1 and rsrl/Acrobot-v1

pytestmark = pytest.mark.ros


def _random_walk(env, reference, seed: int, steps: int):
    """Step both with the same random actions; each rsrl episode (reset unseeded after the first)
    must be gymnasium's episode after reset(seed=info["episode_seed"]), observation for
    observation, reward for reward, flag for flag."""
    obs, info = env.reset(seed=seed)
    again, again_info = env.reset(seed=seed)   # a seeded reset is reproducible
    np.testing.assert_array_equal(obs, again)
    assert again_info["episode_seed"] == info["episode_seed"] == seed   # gymnasium's reset(seed=seed)
    expected, _ = reference.reset(seed=info["episode_seed"])
    np.testing.assert_array_equal(obs, expected)
    seeds = {info["episode_seed"]}
    actions = np.random.default_rng(seed).integers(env.action_space.n, size=steps)
    episodes = 0
    for action in actions:
        got = env.step(int(action))
        want = reference.step(int(action))
        np.testing.assert_array_equal(got[0], want[0])
        assert got[1:4] == want[1:4]
        if got[2] or got[3]:
            episodes += 1
            obs, info = env.reset()
            assert info["episode_seed"] not in seeds   # every episode has a seed of its own
            seeds.add(info["episode_seed"])
            np.testing.assert_array_equal(obs, reference.reset(seed=info["episode_seed"])[0])
    return episodes, info


@pytest.mark.parametrize("kind, steps", [("CartPole", 1500), ("Acrobot", 600)])
def test_same_seed_gives_gymnasiums_observations(kind, steps):
    env = gym.make(f"rsrl/{kind}-v1", start_node=True, node_parameters={"max_episode_steps": 100})
    reference = gym.make(f"{kind}-v1", max_episode_steps=100)
    try:
        assert env.observation_space == reference.observation_space
        assert env.action_space == reference.action_space
        episodes, info = _random_walk(env, reference, seed=7, steps=steps)
        assert episodes >= 5   # resets after the end of an episode (the node's autoreset) are covered
        assert info["pole_length"] == pytest.approx(0.5 if kind == "CartPole" else 1.0)
        # a seeded reset in the middle of an episode goes through env/reset and restarts the stream
        env.step(0)
        reference.step(0)
        episodes, _ = _random_walk(env, reference, seed=8, steps=200)
    finally:
        env.close()


def test_pendulum_is_gymnasiums_pendulum_with_box_spaces_and_passes_check_env():
    """rsrl/Pendulum-v1: continuous actions (Action.action_values); each episode is gymnasium's
    Pendulum-v1 after reset(seed=info["episode_seed"]) with the same float32 actions; info carries
    the physical parameters; gymnasium's checker passes."""
    from gymnasium.utils.env_checker import check_env

    env = gym.make("rsrl/Pendulum-v1", start_node=True, node_parameters={"max_episode_steps": 30})
    reference = gym.make("Pendulum-v1", max_episode_steps=30)
    try:
        assert env.observation_space == reference.observation_space
        assert env.action_space == reference.action_space
        obs, info = env.reset(seed=11)
        assert info["episode_seed"] == 11 and info["parameters"] == {"m": 1.0, "l": 1.0, "g": 10.0}
        np.testing.assert_array_equal(obs, reference.reset(seed=info["episode_seed"])[0])
        rng = np.random.default_rng(3)
        episodes = 0
        for _ in range(75):   # beyond the bounds too: both clip
            action = rng.uniform(-2.5, 2.5, size=1).astype(np.float32)
            got, want = env.step(action), reference.step(action)
            np.testing.assert_array_equal(got[0], want[0])
            assert got[1:4] == want[1:4]
            assert got[4]["parameters"] == {"m": 1.0, "l": 1.0, "g": 10.0}
            if got[2] or got[3]:
                episodes += 1
                obs, info = env.reset()
                np.testing.assert_array_equal(obs, reference.reset(seed=info["episode_seed"])[0])
        assert episodes == 2
        check_env(env.unwrapped, skip_render_check=True)
    finally:
        env.close()


def test_passes_gymnasiums_and_sb3s_env_checkers():
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = gym.make("rsrl/CartPole-v1", start_node=True)
    try:
        check_env(env.unwrapped, skip_render_check=True)
        sb3_check_env(env.unwrapped, warn=True)
    finally:
        env.close()


def test_info_carries_run_episode_and_the_physical_parameters_of_the_episode():
    env = gym.make("rsrl/CartPole-v1", start_node=True, namespace="/gym_info",
                   node_parameters={"pole_length": 0.8, "max_episode_steps": 5})
    try:
        _, first = env.reset(seed=1)
        assert first["pole_length"] == pytest.approx(0.8) and first["step"] == 0 and first["run_id"] != 0
        for t in range(1, 6):
            _, _, terminated, truncated, info = env.step(0)
            assert info["step"] == t and info["run_id"] == first["run_id"] and info["pole_length"] == 0.8
        assert truncated or terminated
        _, after = env.reset()
        assert after["episode"] == first["episode"] + 1 and after["run_id"] == first["run_id"]
        with pytest.raises(gym.error.InvalidAction):
            env.step(2)
    finally:
        env.close()


class _SeededNextStepVectorEnv:
    """gymnasium CartPole-v1 x N with gymnasium's NEXT_STEP autoreset, each environment reset with
    the seed the env node reports for its new episode: the reference for the env node's rule."""

    def __init__(self, num_envs, max_episode_steps):
        self.envs = [gym.make("CartPole-v1", max_episode_steps=max_episode_steps) for _ in range(num_envs)]
        self.ended = np.zeros(num_envs, dtype=bool)

    def reset(self, seeds):
        self.ended[:] = False
        return np.stack([env.reset(seed=int(s))[0] for env, s in zip(self.envs, seeds)])

    def step(self, actions, seeds):
        out = []
        for i, (env, action) in enumerate(zip(self.envs, actions)):
            if self.ended[i]:   # NEXT_STEP: this step ignores the action and starts the next episode
                out.append((env.reset(seed=int(seeds[i]))[0], 0.0, False, False))
                self.ended[i] = False
            else:
                obs, reward, terminated, truncated, _ = env.step(int(action))
                out.append((obs, reward, terminated, truncated))
                self.ended[i] = terminated or truncated
        obs, rewards, terminated, truncated = zip(*out)
        return np.stack(obs), np.array(rewards), np.array(terminated), np.array(truncated)

    def close(self):
        for env in self.envs:
            env.close()


def test_vector_env_is_one_env_node_and_matches_gymnasiums_vector_env():
    envs = gym.make_vec("rsrl/CartPole-v1", num_envs=4, start_node=True, max_episode_steps=60)
    reference_vector = gym.make_vec("CartPole-v1", num_envs=4, vectorization_mode="sync")
    reference = _SeededNextStepVectorEnv(4, max_episode_steps=60)
    try:
        assert envs.metadata["autoreset_mode"] == reference_vector.metadata["autoreset_mode"]
        obs, infos = envs.reset(seed=11)
        assert list(infos["episode_seed"]) == [11, 12, 13, 14]   # gymnasium's reset(seed=11): 11 + i
        np.testing.assert_array_equal(obs, reference.reset(infos["episode_seed"]))
        assert list(infos["episode"]) == [infos["episode"][0]] * 4
        rng = np.random.default_rng(0)
        ended = 0
        for _ in range(300):
            actions = rng.integers(2, size=4)
            got = envs.step(actions)
            want = reference.step(actions, got[4]["episode_seed"])
            for a, b in zip(got[:4], want):
                np.testing.assert_array_equal(a, b)
            ended += int(got[2].sum() + got[3].sum())
        assert ended >= 8   # next-step autoresets of single environments happened and matched
    finally:
        envs.close()
        reference_vector.close()
        reference.close()


def test_close_leaves_nothing_running():
    env = gym.make("rsrl/CartPole-v1", start_node="process", namespace="/gym_close")
    process = env.unwrapped.link.process
    env.reset(seed=0)
    env.step(1)
    env.close()
    assert process.poll() is not None   # the env node it started has exited
    assert env.unwrapped._link._closed
    with pytest.raises(gym.error.ClosedEnvironmentError):
        env.step(0)


def test_a_killed_env_node_raises_in_step_instead_of_hanging():
    env = gym.make("rsrl/CartPole-v1", start_node="process", namespace="/gym_killed", timeout=3.0)
    try:
        env.reset(seed=0)
        process = env.unwrapped.link.process
        os.killpg(process.pid, signal.SIGKILL)
        process.wait(5)
        start = time.monotonic()
        with pytest.raises(EnvNodeError, match="exited with code"):
            env.step(0)
        assert time.monotonic() - start < 3.5
    finally:
        env.close()


def test_a_quiet_topic_raises_within_the_timeout(tmp_path):
    """An env node that still exists but stops answering (here: stopped with SIGSTOP)."""
    node = start_node("rsrl_env_node", "env_node", tmp_path, ros_args=["-r", "__ns:=/gym_quiet"])
    try:
        env = gym.make("rsrl/CartPole-v1", namespace="/gym_quiet", timeout=1.5)
        try:
            env.reset(seed=0)
            env.step(0)
            os.kill(node.popen.pid, signal.SIGSTOP)
            start = time.monotonic()
            with pytest.raises(EnvNodeError, match="went quiet"):
                env.step(0)
            assert 1.4 < time.monotonic() - start < 3.0
        finally:
            os.kill(node.popen.pid, signal.SIGCONT)
            env.close()
    finally:
        node.interrupt()


def test_no_env_node_is_a_clear_error():
    start = time.monotonic()
    with pytest.raises(EnvNodeError, match="no env node found in namespace '/nobody_here'"):
        gym.make("rsrl/CartPole-v1", namespace="/nobody_here", startup_timeout=1.0)
    assert time.monotonic() - start < 5


def test_a_node_of_another_kind_is_a_clear_error(tmp_path):
    node = start_node("rsrl_env_node", "env_node", tmp_path, ros_args=["-r", "__ns:=/gym_kind", "-p", "env:=Acrobot"])
    try:
        wait_for(lambda: "run id" in node.output, 20, "the env node to start", process=node)
        env = gym.make("rsrl/CartPole-v1", namespace="/gym_kind", timeout=2.0)
        try:
            with pytest.raises(EnvNodeError, match="runs Acrobot"):
                env.reset(seed=0)
        finally:
            env.close()
    finally:
        node.interrupt()
