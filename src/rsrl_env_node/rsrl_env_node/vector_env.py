"""N CartPole or Acrobot environments stepped together with numpy, plus pole-length perturbation.

Equivalence with gymnasium (``gym.make("CartPole-v1")`` / ``"Acrobot-v1"``, i.e. with the
TimeLimit wrapper):
- environment i owns the reset stream gymnasium would have after ``reset(seed=seed + i)``
  (PCG64 over ``SeedSequence(seed + i)``, as ``gymnasium.utils.seeding.np_random``); a reset
  without a seed continues that stream;
- ``step`` returns gymnasium's observation (float32), reward, terminated, and
  ``truncated = episode_steps >= max_episode_steps`` (TimeLimit; both can be True together).
There is no autoreset: reset the finished environments with ``reset(mask=done)``.

Per-episode seeds (``seed_every_episode=True``, what the env node runs): instead of one stream
per environment that every reset continues, environment i draws a seed for each episode from a
seed stream (:func:`episode_seed`, stream seed ``seed + i``, whose first episode has the seed
``seed + i`` itself) and its initial state is
gymnasium's ``reset(seed=episode_seed)``. ``episode_seed`` [N] holds each current episode's seed.
So an episode is a function of its seed and its pole length alone, however many episodes ran
before it in another environment or were abandoned; ``reset(seed=s)`` restarts the streams (the
episode it starts is episode 0 of stream ``s + i``). docs/reproducibility.md states the rule.

Pole length: ``set_pole_length`` only records a pending value; it takes effect at that
environment's next reset, never mid-episode. Optional per-episode randomisation draws the length
uniformly from a range at each reset from a separate per-environment RNG, so the
gymnasium-equivalent reset stream is untouched.
"""
import math
import numbers

import numpy as np

from . import acrobot, cartpole

MODELS = {"CartPole": cartpole, "Acrobot": acrobot}
LENGTH_CONVENTIONS = ("consistent", "paper")
DEFAULT_MAX_EPISODE_STEPS = 500  # gymnasium's registration of both v1 environments
PAPER_MAX_EPISODE_STEPS = 200  # the authors' protocol
_LENGTH_RNG_TAG = 0x52535231  # mixed into the randomisation seed so it never equals the reset stream


def _model(kind):
    if kind not in MODELS:
        raise ValueError(f"unknown environment kind {kind!r}; expected one of {sorted(MODELS)}")
    return MODELS[kind]


def pole_length_range(kind):
    """(min, max) valid pole length in metres for ``kind``."""
    model = _model(kind)
    return model.MIN_LENGTH, model.MAX_LENGTH


def check_pole_length(kind, value):
    """None if ``value`` is a valid pole length for ``kind`` (metres), else the reason why not.

    Integers are accepted (``ros2 param set /env pole_length 1`` sends an INTEGER); booleans,
    strings and other non-numbers, NaN, inf, non-positive and out-of-range values are not.
    """
    lo, hi = pole_length_range(kind)
    if isinstance(value, bool | np.bool_) or not isinstance(value, numbers.Real):
        return f"pole length must be a number in metres, got {type(value).__name__} {value!r}"
    value = float(value)
    if math.isnan(value):
        return "pole length must be a number in metres, got NaN"
    if math.isinf(value):
        return f"pole length must be finite, got {value}"
    if value <= 0.0:
        return f"pole length must be positive, got {value} m"
    if not lo <= value <= hi:
        return f"pole length {value} m is outside the valid {kind} range [{lo}, {hi}] m"
    return None


def _checked_length(kind, value):
    reason = check_pole_length(kind, value)
    if reason is not None:
        raise ValueError(reason)
    return float(value)


EPISODE_SEED_BITS = 63   # episode seeds fit an int64 (and EnvStep's uint64)


def episode_seed(stream_seed: int, index: int) -> int:
    """Seed of episode ``index`` (0, 1, ...) of the seed stream ``stream_seed``.

    The first episode's seed is the stream seed itself, so a reset with seed s starts the episode
    of gymnasium's ``reset(seed=s)``; each later one is numpy's way of deriving independent child
    streams (SeedSequence spawn keys), 63 bits."""
    if not (isinstance(stream_seed, numbers.Integral) and stream_seed >= 0):
        raise ValueError(f"seed must be a non-negative integer, got {stream_seed!r}")
    if index == 0:
        return int(stream_seed)
    state = np.random.SeedSequence(int(stream_seed), spawn_key=(int(index),)).generate_state(1, np.uint64)
    return int(state[0]) >> (64 - EPISODE_SEED_BITS)


class EpisodeSeedStreams:
    """Per-episode seeds of N environments (docs/reproducibility.md): environment i's seed stream
    (stream seed ``seed + i``), the index of its next episode, and its current episode's seed
    (``current`` [N] uint64). Shared by VectorEnv and env_kinds' continuous kinds."""

    def __init__(self, num_envs: int, seed=None):
        self.stream_seed = np.full(num_envs, -1, dtype=np.int64)
        self.stream_index = np.zeros(num_envs, dtype=np.int64)
        self.current = np.zeros(num_envs, dtype=np.uint64)
        if seed is not None:
            self.stream_seed[:] = int(seed) + np.arange(num_envs)

    def next(self, ids, seed=None) -> list:
        """The seed of the episode each of ``ids`` starts now; ``seed`` restarts their streams
        at ``seed + i`` first."""
        ids = np.asarray(ids, dtype=np.int64)
        if seed is not None:
            self.stream_seed[ids] = int(seed) + ids
            self.stream_index[ids] = 0
        seeds = []
        for i in ids:
            if self.stream_seed[i] < 0:   # never seeded: a stream from fresh OS entropy
                self.stream_seed[i] = int(np.random.SeedSequence().generate_state(1, np.uint64)[0] >> 2)
                self.stream_index[i] = 0
            value = episode_seed(int(self.stream_seed[i]), int(self.stream_index[i]))
            self.stream_index[i] += 1
            self.current[i] = value
            seeds.append(value)
        return seeds


def _np_random(seed):
    """gymnasium.utils.seeding.np_random without importing gymnasium: (Generator, entropy)."""
    if seed is not None and not (isinstance(seed, numbers.Integral) and seed >= 0):
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    seed_seq = np.random.SeedSequence(None if seed is None else int(seed))
    return np.random.Generator(np.random.PCG64(seed_seq)), seed_seq.entropy


class VectorEnv:
    """``num_envs`` environments of one kind; every array has the environments on axis 0."""

    def __init__(
        self,
        kind="CartPole",
        num_envs=1,
        max_episode_steps=DEFAULT_MAX_EPISODE_STEPS,
        pole_length=None,
        length_convention="consistent",
        seed=None,
        length_range=None,
        seed_every_episode=False,
    ):
        self.kind = kind
        self._m = _model(kind)
        if length_convention not in LENGTH_CONVENTIONS:
            raise ValueError(
                f"unknown length convention {length_convention!r}; expected one of {LENGTH_CONVENTIONS}"
            )
        if int(num_envs) < 1 or int(max_episode_steps) < 1:
            raise ValueError("num_envs and max_episode_steps must be >= 1")
        self.num_envs = int(num_envs)
        self.max_episode_steps = int(max_episode_steps)
        self.length_convention = length_convention
        self.observation_size = self._m.OBSERVATION_SIZE
        self.num_actions = self._m.NUM_ACTIONS
        self.nominal_pole_length = self._m.NOMINAL_LENGTH
        self.min_pole_length, self.max_pole_length = self._m.MIN_LENGTH, self._m.MAX_LENGTH

        n = self.num_envs
        length = self.nominal_pole_length if pole_length is None else _checked_length(kind, pole_length)
        self._length = np.full(n, length)  # in force
        self._pending_length = self._length.copy()  # applied at each environment's next reset
        self._params = self._m.physics_for_length(self._length, length_convention)
        self._length_range = None
        self.set_length_randomization(length_range)

        self.state = np.zeros((n, 4))  # float64 physical state
        self._obs = np.zeros((n, self.observation_size), dtype=np.float32)
        self.episode_steps = np.zeros(n, dtype=np.int64)
        self._terminated_before = np.zeros(n, dtype=bool)
        self._was_reset = np.zeros(n, dtype=bool)
        self._rngs = [None] * n  # gymnasium-equivalent reset streams, created lazily if unseeded
        self._length_rngs = [None] * n
        self.seed_every_episode = bool(seed_every_episode)
        self._episode_seeds = EpisodeSeedStreams(n, seed if self.seed_every_episode else None)
        if seed is not None and not self.seed_every_episode:
            self._seed(seed, range(n))

    # --- pole length --------------------------------------------------------------------------
    @property
    def pole_length(self):
        """Pole length in force in each environment [N] (m) (a copy)."""
        return self._length.copy()

    @property
    def pending_pole_length(self):
        """Length each environment will take at its next reset when not randomising [N] (m)."""
        return self._pending_length.copy()

    @property
    def length_range(self):
        """(low, high) of per-episode length randomisation, or None."""
        return self._length_range

    def set_pole_length(self, value, env_ids=None):
        """Use ``value`` (m) from the next reset of ``env_ids`` (default: all). Raises ValueError."""
        ids = slice(None) if env_ids is None else np.asarray(env_ids, dtype=np.int64)
        self._pending_length[ids] = _checked_length(self.kind, value)

    def set_length_randomization(self, length_range):
        """Draw each episode's length ~ U(low, high) at reset; None turns it off (next reset)."""
        if length_range is None:
            self._length_range = None
            return
        low, high = length_range
        low, high = _checked_length(self.kind, low), _checked_length(self.kind, high)
        if low > high:
            raise ValueError(f"length range low {low} m is above high {high} m")
        self._length_range = (low, high)

    # --- episodes -----------------------------------------------------------------------------
    @property
    def episode_seed(self):
        """seed_every_episode: the seed of each environment's current episode [N] (uint64, a copy)."""
        return self._episode_seeds.current.copy()

    def _seed(self, seed, ids):
        for i in ids:
            self._rngs[i], entropy = _np_random(seed + i)
            self._length_rngs[i] = np.random.default_rng([_LENGTH_RNG_TAG, entropy])

    def _seed_episodes(self, seed, ids):
        """seed_every_episode: the next episode's seed from each environment's stream, and its
        reset stream (and length draw) seeded with it, as gymnasium's reset(seed=episode_seed)."""
        for i, value in zip(ids, self._episode_seeds.next(ids, seed)):
            self._rngs[i], entropy = _np_random(value)
            self._length_rngs[i] = np.random.default_rng([_LENGTH_RNG_TAG, entropy])

    def reset(self, seed=None, mask=None):
        """Reset every environment, or those where ``mask`` [N] is True; returns obs [N, D].

        With ``seed``, environment i is reseeded with ``seed + i`` first (gymnasium's vector
        convention); without, its stream continues. Rows not reset keep their last observation.
        With seed_every_episode, ``seed`` restarts the seed streams instead (module docstring).
        """
        ids = np.arange(self.num_envs) if mask is None else np.flatnonzero(np.asarray(mask, dtype=bool))
        if self.seed_every_episode:
            self._seed_episodes(seed, ids)
        elif seed is not None:
            self._seed(seed, ids)
        for i in ids:
            if self._rngs[i] is None:  # never seeded: fresh OS entropy, as gymnasium
                self._rngs[i], entropy = _np_random(None)
                self._length_rngs[i] = np.random.default_rng([_LENGTH_RNG_TAG, entropy])
        if len(ids) == 0:
            return self._obs.copy()

        if self._length_range is not None:
            low, high = self._length_range
            self._length[ids] = [self._length_rngs[i].uniform(low, high) for i in ids]
        else:
            self._length[ids] = self._pending_length[ids]
        new_params = self._m.physics_for_length(self._length[ids], self.length_convention)
        for name, values in new_params.items():
            self._params[name][ids] = values

        rows = np.stack([self._m.initial_state(self._rngs[i]) for i in ids])
        self._obs[ids] = self._m.observation(rows)  # in the draw's dtype, as gymnasium
        self.state[ids] = rows
        self.episode_steps[ids] = 0
        self._terminated_before[ids] = False
        self._was_reset[ids] = True
        return self._obs.copy()

    def step(self, actions):
        """Step all N environments with integer ``actions`` [N].

        Returns (obs float32 [N, D], reward float64 [N], terminated bool [N], truncated bool [N]).
        No autoreset: an environment that is done keeps stepping until you reset it.
        """
        actions = np.asarray(actions)
        if actions.shape != (self.num_envs,) or not np.issubdtype(actions.dtype, np.integer):
            raise ValueError(f"actions must be integers of shape ({self.num_envs},), got {actions.dtype} {actions.shape}")
        if actions.min() < 0 or actions.max() >= self.num_actions:
            raise ValueError(f"actions must be in [0, {self.num_actions}), got {actions}")
        if not self._was_reset.all():
            raise RuntimeError("call reset() before step() for every environment")
        if self.num_envs == 1 and hasattr(self._m, "step_one"):
            return self._step_one(int(actions[0]))

        self.state, terminated = self._m.step(self.state, actions, self._params)
        reward = self._m.reward(terminated, self._terminated_before)
        self._terminated_before |= terminated
        self.episode_steps += 1
        truncated = self.episode_steps >= self.max_episode_steps
        self._obs = self._m.observation(self.state)
        return self._obs.copy(), reward, terminated, truncated


    def _step_one(self, action: int):
        """step() of a single environment, its physics on plain floats (the model's step_one): the same numbers."""
        state, terminated = self._m.step_one(self.state[0].tolist(), action, float(self._params["length"][0]),
                                             float(self._params["polemass_length"][0]))
        self.state[0] = state
        terminated = np.array([terminated])
        reward = self._m.reward(terminated, self._terminated_before)
        self._terminated_before |= terminated
        self.episode_steps += 1
        truncated = self.episode_steps >= self.max_episode_steps
        self._obs = self._m.observation(self.state)
        return self._obs.copy(), reward, terminated, truncated


def make_vector_env(
    kind="CartPole",
    num_envs=1,
    max_episode_steps=DEFAULT_MAX_EPISODE_STEPS,
    pole_length=None,
    length_convention="consistent",
    seed=None,
    length_range=None,
    seed_every_episode=False,
):
    """``num_envs`` numpy-vectorised ``kind`` ("CartPole" | "Acrobot") environments.

    pole_length: CartPole half-length / Acrobot LINK_LENGTH_1 in metres (None: nominal 0.5 / 1.0).
    length_convention: "consistent" (physics follows the length) or "paper" (the authors' code).
    seed: environment i's reset stream is gymnasium's for ``seed + i``.
    length_range: (low, high) to draw each episode's length uniformly, or None.
    seed_every_episode: each episode seeded from the environment's seed stream, as the env node
    does (module docstring); then ``seed`` is the streams' seed.
    """
    return VectorEnv(kind, num_envs, max_episode_steps, pole_length, length_convention, seed, length_range,
                     seed_every_episode)
