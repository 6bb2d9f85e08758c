"""Cart-pole physics, vectorised over N environments (leading axis of every array).

A transcription of gymnasium's ``CartPole-v1`` (classic_control/cartpole.py, itself Sutton's
pole.c): same constants, same operation order, same explicit Euler step, so that at the nominal
pole length every observation, reward and termination equals gymnasium's bit for bit.

State per environment, float64: ``[x (m), x_dot (m/s), theta (rad, 0 = upright), theta_dot (rad/s)]``.
Observation: the state cast to float32 (gymnasium does the same).
"""
import math

import numpy as np

from rsrl_common.env_spec import ENV_SPECS

SPEC = ENV_SPECS["CartPole"]  # sizes, nominal length, length range, rate: written once there

# --- Physical constants (SI units), exactly gymnasium's -------------------------------------
GRAVITY = 9.8  # m/s^2
MASSCART = 1.0  # kg
MASSPOLE = 0.1  # kg
TOTAL_MASS = MASSPOLE + MASSCART  # kg, summed in the same order as gymnasium
NOMINAL_LENGTH = 0.5  # m, HALF the pole's length (distance pivot -> centre of mass)
FORCE_MAG = SPEC.action_effort[1][0]  # 10 N, pushed left (action 0) or right (action 1)
TAU = 1.0 / SPEC.physical_rate_hz  # s between state updates (0.02)

# --- Episode end -----------------------------------------------------------------------------
THETA_THRESHOLD_RADIANS = 12 * 2 * math.pi / 360  # 12 degrees, same expression as gymnasium
X_THRESHOLD = 2.4  # m

RESET_LOW, RESET_HIGH = -0.05, 0.05  # every state component ~ U(-0.05, 0.05) at reset

OBSERVATION_SIZE = SPEC.observation_size
NUM_ACTIONS = SPEC.num_actions

# --- Valid half-lengths for perturbation -------------------------------------------------------
# One decade either side of nominal (0.05 .. 5.0 m), which covers the paper's test range
# 0.2 .. 0.8 with a wide margin. Below 0.05 m the pole's small-angle fall rate
# omega = sqrt(g / (l (4/3 - m_p/M))) exceeds ~12.6 1/s, so omega * TAU > 0.25 and the explicit
# Euler step no longer follows the fall (the integrator, not the physics, would decide the
# result). Above 5 m the 0.1 kg pole would be a 10 m rod; the range is kept symmetric in log.
MIN_LENGTH, MAX_LENGTH = SPEC.parameter("pole_length").valid_range  # m


def physics_for_length(length, convention):
    """Per-environment physical parameters for half-lengths ``length`` [N] (m).

    ``"consistent"``: ``polemass_length = masspole * length`` follows the new length.
    ``"paper"``: the authors' code sets only ``env.unwrapped.length``, so ``polemass_length``
    keeps its nominal 0.05 kg m (masspole * 0.5): the rotational equation sees the new length,
    the coupling terms do not.
    """
    length = np.asarray(length, dtype=np.float64)
    if convention == "consistent":
        polemass_length = MASSPOLE * length
    elif convention == "paper":
        polemass_length = np.full_like(length, MASSPOLE * NOMINAL_LENGTH)
    else:
        raise ValueError(f"unknown length convention {convention!r}")
    return {"length": length, "polemass_length": polemass_length}


def initial_state(rng):
    """One environment's reset state, drawn exactly as gymnasium does (float64, shape [4])."""
    return rng.uniform(low=RESET_LOW, high=RESET_HIGH, size=(4,))


def observation(state):
    """float32 observation [N, 4] from states [N, 4]."""
    return state.astype(np.float32)


def step(state, actions, params):
    """Advance states [N, 4] by one TAU with integer actions [N]. Returns (new_state, terminated).

    Equations of motion from Florian, "Correct equations for the dynamics of the cart-pole
    system" (2007), frictionless, written in gymnasium's order of operations.
    ``params`` holds ``length`` and ``polemass_length`` [N]; ``masspole``, ``total_mass``,
    ``force_mag`` and ``gravity`` [N] are optional (gymnasium's constants when absent, the same
    numbers: rsrl_env_node.env_kinds sets them for perturbed masses, force and gravity).
    """
    x, x_dot, theta, theta_dot = state.T
    length, polemass_length = params["length"], params["polemass_length"]
    masspole, total_mass = params.get("masspole", MASSPOLE), params.get("total_mass", TOTAL_MASS)
    force_mag, gravity = params.get("force_mag", FORCE_MAG), params.get("gravity", GRAVITY)
    force = np.where(actions == 1, force_mag, -force_mag)  # N
    costheta = np.cos(theta)
    sintheta = np.sin(theta)

    temp = (force + polemass_length * np.square(theta_dot) * sintheta) / total_mass
    thetaacc = (gravity * sintheta - costheta * temp) / (  # rad/s^2
        length * (4.0 / 3.0 - masspole * np.square(costheta) / total_mass)
    )
    xacc = temp - polemass_length * thetaacc * costheta / total_mass  # m/s^2

    # Explicit Euler (gymnasium's default "euler" integrator): positions use the OLD velocities.
    new_state = np.stack(
        (
            x + TAU * x_dot,
            x_dot + TAU * xacc,
            theta + TAU * theta_dot,
            theta_dot + TAU * thetaacc,
        ),
        axis=1,
    )
    x, theta = new_state[:, 0], new_state[:, 2]
    terminated = (
        (x < -X_THRESHOLD)
        | (x > X_THRESHOLD)
        | (theta < -THETA_THRESHOLD_RADIANS)
        | (theta > THETA_THRESHOLD_RADIANS)
    )
    return new_state, terminated


def step_one(state, action, length, polemass_length, masspole=MASSPOLE, total_mass=TOTAL_MASS,
             force_mag=FORCE_MAG, gravity=GRAVITY):
    """step() for one environment on plain floats: state (x, x_dot, theta, theta_dot), action 0/1.

    The same equations in the same order; Python floats round every operation as numpy's float64
    does, and math.cos/sin give numpy's values (tests/test_env_core.py holds both paths to
    gymnasium's numbers). Numpy's per-call overhead on arrays of one element is ~40 us a step
    in the one-environment loop, about a third of its Python work; this costs a few us.
    Returns (new_state tuple, terminated).
    """
    x, x_dot, theta, theta_dot = state
    force = force_mag if action == 1 else -force_mag  # N
    costheta = math.cos(theta)
    sintheta = math.sin(theta)

    temp = (force + polemass_length * (theta_dot * theta_dot) * sintheta) / total_mass
    thetaacc = (gravity * sintheta - costheta * temp) / (  # rad/s^2
        length * (4.0 / 3.0 - masspole * (costheta * costheta) / total_mass)
    )
    xacc = temp - polemass_length * thetaacc * costheta / total_mass  # m/s^2

    x, x_dot, theta, theta_dot = (x + TAU * x_dot, x_dot + TAU * xacc,
                                  theta + TAU * theta_dot, theta_dot + TAU * thetaacc)
    terminated = (x < -X_THRESHOLD or x > X_THRESHOLD
                  or theta < -THETA_THRESHOLD_RADIANS or theta > THETA_THRESHOLD_RADIANS)
    return (x, x_dot, theta, theta_dot), terminated


def reward(terminated, terminated_before):
    """+1 per step, INCLUDING the terminating step (gymnasium's default reward).

    Stepping on after termination (undefined behaviour in gymnasium, which warns) gives 0 for
    every further terminal step until reset, as gymnasium's ``steps_beyond_terminated`` does.
    """
    return np.where(terminated & terminated_before, 0.0, 1.0)
