"""Pendulum physics, vectorised over N environments (leading axis of every array).

A transcription of gymnasium's ``Pendulum-v1`` (classic_control/pendulum.py): a rod of mass m and
length l on a frictionless pivot, torque u at the pivot, one semi-implicit Euler step of
dt = 0.05 s, in gymnasium's order of operations and dtypes so that every observation and reward
equals gymnasium's bit for bit at any m, l, g.

State per environment, float64: ``[theta (rad, 0 = upright), theta_dot (rad/s)]``.
Observation, float32: ``[cos theta, sin theta, theta_dot]``.
Action: the torque u in N m, clipped to [-2, 2] (gymnasium clips inside ``step``).
Reward: ``-(angle_normalize(theta)^2 + 0.1 theta_dot^2 + 0.001 u^2)``; never terminates
(Pendulum-v1's TimeLimit truncates at 200 steps).
"""
import numpy as np

from rsrl_common.env_spec import ALL_ENV_SPECS

SPEC = ALL_ENV_SPECS["Pendulum"]  # sizes, torque bounds, parameters, rate: written once there

# --- Physical constants (SI units), exactly gymnasium's -------------------------------------
DT = 1.0 / SPEC.physical_rate_hz  # s (0.05)
MAX_SPEED = 8  # rad/s, an int as in gymnasium (np.clip with int bounds keeps float64)
MAX_TORQUE = SPEC.action_high[0]  # N m (2.0)
GRAVITY = SPEC.parameter("g").nominal  # m/s^2 (gymnasium's default g = 10.0)
MASS = SPEC.parameter("m").nominal  # kg (1.0)
LENGTH = SPEC.parameter("l").nominal  # m (1.0)

# theta ~ U(-pi, pi), theta_dot ~ U(-1, 1) at reset (gymnasium's DEFAULT_X, DEFAULT_Y)
RESET_HIGH = np.array([np.pi, 1.0])

OBSERVATION_SIZE = SPEC.observation_size


def initial_state(rng):
    """One environment's reset state, drawn exactly as gymnasium does (float64, shape [2])."""
    return rng.uniform(low=-RESET_HIGH, high=RESET_HIGH)


def observation(state):
    """float32 observation [N, 3] from states [N, 2] (cos/sin in float64, then rounded)."""
    theta, theta_dot = state.T
    return np.stack((np.cos(theta), np.sin(theta), theta_dot), axis=1).astype(np.float32)


def angle_normalize(x):
    """Angle wrapped to [-pi, pi), gymnasium's expression."""
    return ((x + np.pi) % (2 * np.pi)) - np.pi


def scalar_square(x):
    """``x ** 2`` element by element, as numpy's (and Python's) scalar power computes it.

    gymnasium's Pendulum squares scalars (np.float64, np.float32, Python floats), which calls libm
    ``pow`` / ``powf``; they round differently from ``x * x`` (what ``array ** 2`` computes) in
    about one value in a thousand. Squaring each element the same way keeps the bits.
    """
    return np.array([v**2 for v in x], dtype=x.dtype)


def step(state, torque, params):
    """Advance states [N, 2] by one DT under torques ``torque`` [N] (N m). Returns (new_state, reward).

    ``params``: ``m`` (kg), ``l`` (m), ``g`` (m/s^2), each [N] float64.
    The torque keeps its dtype as in gymnasium: a float32 action makes the torque terms float32
    (numpy multiplies a Python float and a float32 scalar in float32), then they join the float64
    state. So the rod's coefficient 3 / (m l^2) is rounded to float32 before it meets a float32
    torque, exactly as gymnasium's Python float is.
    """
    theta, theta_dot = state.T
    g, m, length = params["g"], params["m"], params["l"]  # gymnasium's g, m, l
    u = np.clip(torque, -MAX_TORQUE, MAX_TORQUE)
    costs = scalar_square(angle_normalize(theta)) + 0.1 * scalar_square(theta_dot) + 0.001 * scalar_square(u)

    torque_gain = 3.0 / (m * scalar_square(length))  # 1/(kg m^2): the rod's inertia about the pivot is m l^2 / 3
    if u.dtype != torque_gain.dtype:
        torque_gain = torque_gain.astype(u.dtype)
    new_theta_dot = theta_dot + (3 * g / (2 * length) * np.sin(theta) + torque_gain * u) * DT
    new_theta_dot = np.clip(new_theta_dot, -MAX_SPEED, MAX_SPEED)
    new_theta = theta + new_theta_dot * DT  # semi-implicit: the angle uses the NEW velocity
    return np.stack((new_theta, new_theta_dot), axis=1), -costs


def step_one(theta, theta_dot, torque, g, m, length):
    """step() for one environment, gymnasium's scalar code itself: numpy scalars and Python floats.

    theta, theta_dot: np.float64; torque: a numpy scalar (its dtype decides the torque terms',
    as in gymnasium); g, m, length: Python floats (a numpy float64 would not be "weak" and
    would promote the float32 torque terms to float64, which gymnasium's Python floats do not).
    Numpy's per-call overhead on arrays of one element is most of a step; this costs a fraction.
    Returns (new_theta, new_theta_dot, reward) as np.float64.
    """
    u = np.clip(torque, -MAX_TORQUE, MAX_TORQUE)
    costs = angle_normalize(theta) ** 2 + 0.1 * theta_dot**2 + 0.001 * (u**2)
    new_theta_dot = theta_dot + (3 * g / (2 * length) * np.sin(theta) + 3.0 / (m * length**2) * u) * DT
    new_theta_dot = np.clip(new_theta_dot, -MAX_SPEED, MAX_SPEED)
    new_theta = theta + new_theta_dot * DT
    return new_theta, new_theta_dot, -costs
