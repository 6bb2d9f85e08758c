"""Every environment kind behind one interface, with named physical parameters (no rclpy).

``make_env(kind, num_envs, ...)`` returns N environments of one kind stepped together:

- ``CartPole``, ``Acrobot``: ``ClassicControlEnv``, the numpy physics of ``vector_env`` (unchanged,
  bit for bit gymnasium's CartPole-v1 / Acrobot-v1) plus masses, force and gravity;
- ``Pendulum``: ``PendulumEnv``, numpy physics bit for bit gymnasium's Pendulum-v1;
- ``InvertedPendulum``, ``InvertedDoublePendulum``, ``Hopper``: ``MujocoEnv``, one gymnasium v5
  environment (MuJoCo) per index.

The interface, the same for all (what ``vector_env.VectorEnv`` offers CartPole/Acrobot):

- ``reset(seed=None, mask=None) -> obs [N, D]``: reset all environments or those where ``mask``
  is True. With ``seed``, environment i is reseeded with ``seed + i`` (gymnasium's vector
  convention: its reset stream is gymnasium's after ``reset(seed=seed + i)``); without, its stream
  continues. A seed given to ``make_env`` seeds the streams the same way. No autoreset.
- ``step(actions) -> (obs [N, D], reward [N], terminated [N], truncated [N])``: discrete kinds
  take integers [N]; continuous kinds floats [N, A] (float32 or float64; [N] when A = 1),
  clipped to the action bounds by the physics as gymnasium does.
  ``truncated = episode_steps >= max_episode_steps`` (TimeLimit). Observations keep gymnasium's
  dtype: float32 for the classic kinds, float64 for MuJoCo.
- ``seed_every_episode=True`` (what the env node runs; docs/reproducibility.md): each episode of
  environment i gets its own seed, episode k of the seed stream ``seed + i`` getting
  ``vector_env.episode_seed(seed + i, k)``, and starts from gymnasium's ``reset(seed=that seed)``;
  ``episode_seed`` [N] holds the current episodes' seeds and ``reset(seed=s)`` restarts the streams.
- ``set_parameter(name, value, env_ids=None)``: a named physical parameter (``spec.parameters``)
  takes ``value`` at the next reset of each environment in ``env_ids`` (default all), never
  mid-episode; a bad value raises ValueError with the reason and changes nothing.
- ``parameter_values()`` / ``pending_parameter_values()``: {name: [N] float64}, in force / to
  come at the next reset.
- ``joint_state() -> (position [N, J], velocity [N, J])`` in the order of ``spec.joints``.
- attributes ``kind``, ``spec`` (rsrl_common.env_spec.EnvSpec), ``num_envs``,
  ``max_episode_steps``, ``observation_size``, ``episode_steps`` [N].
"""
from __future__ import annotations

import math
import numbers

import numpy as np

from rsrl_common.env_spec import ALL_ENV_KINDS, ALL_ENV_SPECS, MUJOCO_KINDS, EnvSpec

from . import acrobot, cartpole, pendulum
from .vector_env import LENGTH_CONVENTIONS, EpisodeSeedStreams, VectorEnv, _np_random

CLASSIC_KINDS = ("CartPole", "Acrobot")


def check_parameter(kind: str, name: str, value) -> str | None:
    """None if ``value`` is valid for physical parameter ``name`` of ``kind``, else the reason."""
    return _spec(kind).check_parameter(name, value)


def _spec(kind: str) -> EnvSpec:
    if kind not in ALL_ENV_SPECS:
        raise ValueError(f"unknown environment kind {kind!r}; expected one of {list(ALL_ENV_KINDS)}")
    return ALL_ENV_SPECS[kind]


def _env_ids(env_ids, num_envs):
    if env_ids is None:
        return np.arange(num_envs)
    ids = np.atleast_1d(np.asarray(env_ids, dtype=np.int64))
    if ids.size and (ids.min() < 0 or ids.max() >= num_envs):
        raise ValueError(f"environment ids must be in [0, {num_envs}), got {ids.tolist()}")
    return ids


def _reset_ids(mask, num_envs):
    return np.arange(num_envs) if mask is None else np.flatnonzero(np.asarray(mask, dtype=bool))


class ParameterTable:
    """Per-environment values of named parameters: those in force and those pending a reset."""

    def __init__(self, spec: EnvSpec, names, num_envs: int):
        self.spec, self.names = spec, tuple(names)
        self.in_force = {name: np.full(num_envs, spec.parameter(name).nominal) for name in self.names}
        self.pending = {name: values.copy() for name, values in self.in_force.items()}

    def set(self, name: str, value, env_ids=None) -> None:
        reason = self.spec.check_parameter(name, value)
        if reason is None and name not in self.names:
            reason = f"{name} is not handled here"
        if reason is not None:
            raise ValueError(reason)
        self.pending[name][_env_ids(env_ids, len(self.pending[name]))] = float(value)

    def apply(self, ids) -> None:
        """The pending values take force in environments ``ids`` (at their reset)."""
        for name in self.names:
            self.in_force[name][ids] = self.pending[name][ids]


class ClassicControlEnv(VectorEnv):
    """CartPole / Acrobot (``vector_env.VectorEnv``) with every parameter of its spec settable.

    ``pole_length`` keeps VectorEnv's behaviour (convention, randomisation). The others change
    constants gymnasium's code holds fixed; each is physically consistent whatever the length
    convention (which concerns ``pole_length`` only, what the paper perturbs):
    CartPole ``masspole`` (polemass_length = masspole x the length the convention uses), ``masscart``, ``force_mag``,
    ``gravity``; Acrobot ``link_length_2`` (its centre of mass at half its length, inertia ~ l^2),
    ``link_mass_1``, ``link_mass_2`` (inertia ~ m). At nominal values every number is gymnasium's.
    """

    def __init__(self, kind="CartPole", num_envs=1, max_episode_steps=None, seed=None,
                 parameters=None, length_convention="consistent", length_range=None, seed_every_episode=False):
        if kind not in CLASSIC_KINDS:
            raise ValueError(f"{kind!r} is not a classic-control kind; expected one of {list(CLASSIC_KINDS)}")
        spec = ALL_ENV_SPECS[kind]
        parameters = dict(parameters or {})
        for name, value in parameters.items():
            reason = spec.check_parameter(name, value)
            if reason is not None:
                raise ValueError(reason)
        super().__init__(kind, num_envs, spec.max_episode_steps if max_episode_steps is None else max_episode_steps,
                         parameters.pop("pole_length", None), length_convention, seed, length_range,
                         seed_every_episode)
        self.spec = spec
        self._table = ParameterTable(spec, [n for n in spec.parameter_names if n != "pole_length"], self.num_envs)
        for name, value in parameters.items():
            self._table.set(name, value)
        self._table.apply(np.arange(self.num_envs))
        self._write_physics()

    # --- named parameters -----------------------------------------------------------------------
    def set_parameter(self, name, value, env_ids=None):
        if name == "pole_length":
            reason = self.spec.check_parameter(name, value)
            if reason is not None:
                raise ValueError(reason)
            self.set_pole_length(value, None if env_ids is None else _env_ids(env_ids, self.num_envs))
        else:
            self._table.set(name, value, env_ids)

    def parameter_values(self):
        return {"pole_length": self.pole_length, **{n: v.copy() for n, v in self._table.in_force.items()}}

    def pending_parameter_values(self):
        return {"pole_length": self.pending_pole_length, **{n: v.copy() for n, v in self._table.pending.items()}}

    def joint_state(self):
        if self.kind == "CartPole":   # x, x_dot, theta, theta_dot
            return self.state[:, [0, 2]].copy(), self.state[:, [1, 3]].copy()
        return self.state[:, :2].astype(np.float64), self.state[:, 2:].astype(np.float64)

    # the constants _write_physics sets beside VectorEnv's (the physics' defaults when absent)
    _OVERRIDES = {"CartPole": ("masspole", "total_mass", "force_mag", "gravity"),
                  "Acrobot": ("link_mass_1", "link_mass_2", "link_com_pos_2", "link_moi_2")}

    def _write_physics(self):
        """Per-environment constants of the physics from the parameters in force."""
        p, t = self._params, self._table.in_force
        if all((values == self.spec.parameter(name).nominal).all() for name, values in t.items()):
            # all nominal: VectorEnv's own constants (the same numbers; Acrobot's RK4 ~15% faster
            # on scalars than on arrays of them)
            for key in self._OVERRIDES[self.kind]:
                p.pop(key, None)
            p.update(self._m.physics_for_length(self._length, self.length_convention))
            return
        if self.kind == "CartPole":
            length = self._length if self.length_convention == "consistent" else cartpole.NOMINAL_LENGTH
            p["masspole"] = t["masspole"].copy()
            p["total_mass"] = t["masspole"] + t["masscart"]   # gymnasium's order: masspole + masscart
            p["polemass_length"] = t["masspole"] * length
            p["force_mag"], p["gravity"] = t["force_mag"].copy(), t["gravity"].copy()
        else:
            link_1 = acrobot.physics_for_length(self._length, self.length_convention)
            p["link_mass_1"], p["link_mass_2"] = t["link_mass_1"].copy(), t["link_mass_2"].copy()
            p["link_moi_1"] = link_1["link_moi_1"] * (t["link_mass_1"] / acrobot.LINK_MASS_1)
            length_2 = t["link_length_2"]
            p["link_com_pos_2"] = length_2 / 2.0
            p["link_moi_2"] = acrobot.LINK_MOI * (length_2 / 1.0) ** 2 * (t["link_mass_2"] / acrobot.LINK_MASS_2)

    # --- episodes -----------------------------------------------------------------------------
    def reset(self, seed=None, mask=None, **kwargs):
        self._table.apply(_reset_ids(mask, self.num_envs))
        obs = super().reset(seed=seed, mask=mask, **kwargs)   # applies pole_length, draws the states
        self._write_physics()
        return obs

    def _step_one(self, action: int):
        """VectorEnv's one-environment fast path, fed the perturbable constants."""
        p = self._params
        if self.kind != "CartPole" or "masspole" not in p:   # Acrobot; all nominal: VectorEnv's own
            return super()._step_one(action)
        state, terminated = cartpole.step_one(
            self.state[0].tolist(), action, float(p["length"][0]), float(p["polemass_length"][0]),
            masspole=float(p["masspole"][0]), total_mass=float(p["total_mass"][0]),
            force_mag=float(p["force_mag"][0]), gravity=float(p["gravity"][0]))
        self.state[0] = state
        terminated = np.array([terminated])
        reward = self._m.reward(terminated, self._terminated_before)
        self._terminated_before |= terminated
        self.episode_steps += 1
        truncated = self.episode_steps >= self.max_episode_steps
        self._obs = self._m.observation(self.state)
        return self._obs.copy(), reward, terminated, truncated


class _ContinuousEnv:
    """What PendulumEnv and MujocoEnv share: sizes, parameters, the time limit, action checks."""

    def __init__(self, kind, num_envs, max_episode_steps, parameters, seed=None, seed_every_episode=False):
        self.kind, self.spec = kind, ALL_ENV_SPECS[kind]
        if max_episode_steps is None:
            max_episode_steps = self.spec.max_episode_steps
        if int(num_envs) < 1 or int(max_episode_steps) < 1:
            raise ValueError("num_envs and max_episode_steps must be >= 1")
        self.num_envs, self.max_episode_steps = int(num_envs), int(max_episode_steps)
        self.observation_size = self.spec.observation_size
        self.action_size = self.spec.action_size
        self.action_low = np.array(self.spec.action_low)
        self.action_high = np.array(self.spec.action_high)
        self.episode_steps = np.zeros(self.num_envs, dtype=np.int64)
        self._was_reset = np.zeros(self.num_envs, dtype=bool)
        self._all_reset = False
        self._table = ParameterTable(self.spec, self.spec.parameter_names, self.num_envs)
        for name, value in (parameters or {}).items():
            self._table.set(name, value)
        self._table.apply(np.arange(self.num_envs))
        self.seed_every_episode = bool(seed_every_episode)
        self._episode_seeds = EpisodeSeedStreams(self.num_envs, seed if self.seed_every_episode else None)

    @property
    def episode_seed(self):
        """seed_every_episode: the seed of each environment's current episode [N] (uint64, a copy)."""
        return self._episode_seeds.current.copy()

    def _next_episode_seeds(self, seed, ids) -> list[int]:
        """seed_every_episode: the seed of the episode each of ``ids`` starts now (``seed``
        restarts their streams at seed + i), drawn as vector_env.VectorEnv draws it."""
        return self._episode_seeds.next(ids, seed)

    def set_parameter(self, name, value, env_ids=None):
        self._table.set(name, value, env_ids)

    def parameter_values(self):
        return {n: v.copy() for n, v in self._table.in_force.items()}

    def pending_parameter_values(self):
        return {n: v.copy() for n, v in self._table.pending.items()}

    def _checked_actions(self, actions):
        """actions as [N, A] in their float dtype, or ValueError."""
        a = np.asarray(actions)
        if a.shape == (self.num_envs,) and self.action_size == 1:
            a = a[:, None]
        if a.shape != (self.num_envs, self.action_size) or a.dtype not in (np.float32, np.float64):
            raise ValueError(f"actions must be float32 or float64 of shape ({self.num_envs}, {self.action_size}), "
                             f"got {a.dtype} {a.shape}")
        if not math.isfinite(a.sum()) and not np.isfinite(a).all():   # the sum: one cheap test
            raise ValueError(f"actions must be finite, got {a.tolist()}")
        if not self._all_reset:
            if not self._was_reset.all():
                raise RuntimeError("call reset() before step() for every environment")
            self._all_reset = True
        return a


class PendulumEnv(_ContinuousEnv):
    """N Pendulum-v1 environments (rsrl_env_node.pendulum), parameters ``m``, ``l``, ``g``."""

    def __init__(self, num_envs=1, max_episode_steps=None, seed=None, parameters=None, seed_every_episode=False):
        super().__init__("Pendulum", num_envs, max_episode_steps, parameters, seed, seed_every_episode)
        n = self.num_envs
        self.state = np.zeros((n, 2))
        self._obs = np.zeros((n, self.observation_size), dtype=np.float32)
        self._rngs = [None] * n   # gymnasium-equivalent reset streams
        if seed is not None and not self.seed_every_episode:
            self._seed(seed, range(n))

    def _seed(self, seed, ids):
        for i in ids:
            self._rngs[i] = _np_random(seed + i)[0]

    def reset(self, seed=None, mask=None):
        ids = _reset_ids(mask, self.num_envs)
        if self.seed_every_episode:   # gymnasium's reset(seed=episode_seed) for each
            for i, value in zip(ids, self._next_episode_seeds(seed, ids)):
                self._rngs[i] = _np_random(value)[0]
        elif seed is not None:
            self._seed(seed, ids)
        for i in ids:
            if self._rngs[i] is None:   # never seeded: fresh OS entropy, as gymnasium
                self._rngs[i] = _np_random(None)[0]
        if len(ids) == 0:
            return self._obs.copy()
        self._table.apply(ids)
        self.state[ids] = np.stack([pendulum.initial_state(self._rngs[i]) for i in ids])
        self._obs[ids] = pendulum.observation(self.state[ids])
        self.episode_steps[ids] = 0
        self._was_reset[ids] = True
        return self._obs.copy()

    def step(self, actions):
        torque = self._checked_actions(actions)[:, 0]
        if self.num_envs == 1:
            self._step_one(torque[0])
        else:
            self.state, reward = pendulum.step(self.state, torque, self._table.in_force)
            self._obs = pendulum.observation(self.state)
            self._reward = reward
        self.episode_steps += 1
        reward = self._reward
        terminated = np.zeros(self.num_envs, dtype=bool)
        return self._obs.copy(), reward, terminated, self.episode_steps >= self.max_episode_steps

    def _step_one(self, torque):
        """One environment on numpy scalars (pendulum.step_one): the same numbers, ~5x faster."""
        p = self._table.in_force
        theta, theta_dot, reward = pendulum.step_one(self.state[0, 0], self.state[0, 1], torque,
                                                     float(p["g"][0]), float(p["m"][0]), float(p["l"][0]))
        self.state[0] = theta, theta_dot
        self._obs[0] = np.cos(theta), np.sin(theta), theta_dot   # rounded to float32 on assignment
        self._reward = np.array([reward])

    def joint_state(self):
        return self.state[:, :1].copy(), self.state[:, 1:].copy()


class MujocoEnv(_ContinuousEnv):
    """N gymnasium MuJoCo v5 environments of one kind (rsrl_env_node.mujoco_tasks)."""

    def __init__(self, kind="InvertedPendulum", num_envs=1, max_episode_steps=None, seed=None, parameters=None,
                 seed_every_episode=False):
        if kind not in MUJOCO_KINDS:
            raise ValueError(f"{kind!r} is not a MuJoCo task; expected one of {list(MUJOCO_KINDS)}")
        super().__init__(kind, num_envs, max_episode_steps, parameters, seed, seed_every_episode)
        from . import mujoco_tasks  # imports mujoco: only when a MuJoCo task is asked for

        self.envs = [mujoco_tasks.make_task(kind) for _ in range(self.num_envs)]
        self._models = [mujoco_tasks.ModelParameters(kind, e.model) for e in self.envs]
        # A seed given here is used by each environment's first reset (as VectorEnv's streams).
        self._first_seed = [None if seed is None or self.seed_every_episode else seed + i
                            for i in range(self.num_envs)]
        self._obs = np.zeros((self.num_envs, self.observation_size))

    def reset(self, seed=None, mask=None):
        ids = _reset_ids(mask, self.num_envs)
        self._table.apply(ids)
        episode_seeds = self._next_episode_seeds(seed, ids) if self.seed_every_episode else None
        for k, i in enumerate(ids):
            self._models[i].write({n: float(v[i]) for n, v in self._table.in_force.items()}, self.envs[i].data)
            if episode_seeds is not None:
                env_seed = episode_seeds[k]
            else:
                env_seed = self._first_seed[i] if seed is None else seed + int(i)
            self._first_seed[i] = None
            self._obs[i] = self.envs[i].reset(seed=env_seed)[0]
        self.episode_steps[ids] = 0
        self._was_reset[ids] = True
        return self._obs.copy()

    def step(self, actions):
        actions = self._checked_actions(actions)
        reward = np.zeros(self.num_envs)
        terminated = np.zeros(self.num_envs, dtype=bool)
        for i, env in enumerate(self.envs):
            self._obs[i], reward[i], terminated[i], _, _ = env.step(actions[i])
        self.episode_steps += 1
        return self._obs.copy(), reward, terminated, self.episode_steps >= self.max_episode_steps

    def joint_state(self):
        return (np.stack([e.data.qpos.copy() for e in self.envs]),
                np.stack([e.data.qvel.copy() for e in self.envs]))

    def model_values(self, env_id=0):
        """The parameter values read back from environment ``env_id``'s MjModel itself."""
        return self._models[env_id].read()

    def body_poses(self, env_id=0):
        """World positions [B, 3] (m) and orientations [B, 4] (w, x, y, z) of every body."""
        data = self.envs[env_id].data
        return data.xpos.copy(), data.xquat.copy()


def make_env(kind="CartPole", num_envs=1, max_episode_steps=None, seed=None, parameters=None,
             length_convention="consistent", length_range=None, seed_every_episode=False):
    """``num_envs`` environments of ``kind`` behind the common interface (module docstring).

    max_episode_steps: None for gymnasium's registration (CartPole/Acrobot 500, Pendulum 200,
    MuJoCo tasks 1000). parameters: {name: value} in force from the start (spec.parameters).
    length_convention, length_range: CartPole/Acrobot only (see vector_env).
    seed_every_episode: each episode seeded from its environment's seed stream (module docstring),
    as the env node runs every kind; then ``seed`` is the streams' seed.
    """
    spec = _spec(kind)
    if kind in CLASSIC_KINDS:
        return ClassicControlEnv(kind, num_envs, max_episode_steps, seed, parameters, length_convention,
                                 length_range, seed_every_episode)
    if length_range is not None:
        raise ValueError(f"length_range (pole length randomisation) applies to {list(CLASSIC_KINDS)} only")
    if length_convention not in LENGTH_CONVENTIONS:
        raise ValueError(f"unknown length convention {length_convention!r}; expected one of {LENGTH_CONVENTIONS}")
    if seed is not None and not (isinstance(seed, numbers.Integral) and seed >= 0):
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    if spec.kind == "Pendulum":
        return PendulumEnv(num_envs, max_episode_steps, seed, parameters, seed_every_episode)
    return MujocoEnv(kind, num_envs, max_episode_steps, seed, parameters, seed_every_episode)
