"""Acrobot physics, vectorised over N environments (leading axis of every array).

A transcription of gymnasium's ``Acrobot-v1`` (classic_control/acrobot.py): the "book"
equations of motion (Sutton & Barto; gymnasium's default ``book_or_nips``), one classic RK4 step
of dt = 0.2 s, angles wrapped to [-pi, pi], velocities clipped, in gymnasium's order of
operations so that at nominal parameters every observation, reward and termination equals
gymnasium's bit for bit.

State per environment, float64: ``[theta1, theta2 (rad), dtheta1, dtheta2 (rad/s)]``;
theta1 = 0 hangs straight down, theta2 is relative to link 1.
Observation, float32: ``[cos theta1, sin theta1, cos theta2, sin theta2, dtheta1, dtheta2]``.
"""
from math import pi

import numpy as np

from rsrl_common.env_spec import ENV_SPECS

SPEC = ENV_SPECS["Acrobot"]  # sizes, nominal length, length range, rate: written once there

# --- Physical constants (SI units), exactly gymnasium's -------------------------------------
DT = 1.0 / SPEC.physical_rate_hz  # s (0.2), one RK4 step per environment step
GRAVITY = 9.8  # m/s^2
NOMINAL_LENGTH = 1.0  # m, LINK_LENGTH_1, the perturbed parameter
LINK_MASS_1 = 1.0  # kg
LINK_MASS_2 = 1.0  # kg
LINK_COM_POS_1 = 0.5  # m, pivot -> centre of mass of link 1 (nominal)
LINK_COM_POS_2 = 0.5  # m
LINK_MOI = 1.0  # kg m^2, moment of inertia of each link about its centre of mass (nominal)
MAX_VEL_1 = 4 * pi  # rad/s
MAX_VEL_2 = 9 * pi  # rad/s
AVAIL_TORQUE = np.array([e[1] for e in SPEC.action_effort])  # -1, 0, +1 N m on the elbow for actions 0, 1, 2
# (link 2's length, 1 m, enters gymnasium's dynamics only through LINK_COM_POS_2.)

RESET_LOW, RESET_HIGH = -0.1, 0.1  # every state component ~ U(-0.1, 0.1) at reset

OBSERVATION_SIZE = SPEC.observation_size
NUM_ACTIONS = SPEC.num_actions

# --- Valid first-link lengths for perturbation -------------------------------------------------
# 0.2 .. 3.0 m: well around the paper's test range 0.7 .. 1.3. The mass matrix stays positive
# definite for any l1 > 0, so the bounds are about meaning, not arithmetic: below 0.2 m link 1
# is a stub (in the "paper" convention its centre of mass, fixed at 0.5 m, would lie far beyond
# its end) and the task degenerates to a single pendulum; above 3 m link 1 dwarfs link 2 and the
# slow, heavy swing makes the 500-step budget rather than the policy decide the outcome.
MIN_LENGTH, MAX_LENGTH = SPEC.parameter("pole_length").valid_range  # m


def physics_for_length(length, convention):
    """Per-environment physical parameters for first-link lengths ``length`` [N] (m).

    ``"paper"``: the authors' code sets only ``LINK_LENGTH_1``; link 1's centre of mass stays at
    0.5 m and its moment of inertia at 1.0 kg m^2.
    ``"consistent"`` (our choice): treat link 1 as the same uniform rod, stretched: its centre of
    mass moves to l/2 and its moment of inertia about the centre scales with l^2
    (I = m l^2 / 12 for a rod, so I(l) = LINK_MOI * (l / 1 m)^2 keeps gymnasium's nominal value).
    Mass stays 1 kg in both, as in the paper. At l = 1 m both equal gymnasium exactly.
    The goal (tip line at -cos t1 - cos(t1 + t2) > 1) is gymnasium's angle test in both
    conventions: the perturbation changes the dynamics, not the task.
    """
    length = np.asarray(length, dtype=np.float64)
    if convention == "consistent":
        com_pos_1 = length / 2.0
        moi_1 = LINK_MOI * (length / NOMINAL_LENGTH) ** 2
    elif convention == "paper":
        com_pos_1 = np.full_like(length, LINK_COM_POS_1)
        moi_1 = np.full_like(length, LINK_MOI)
    else:
        raise ValueError(f"unknown length convention {convention!r}")
    return {"link_length_1": length, "link_com_pos_1": com_pos_1, "link_moi_1": moi_1}


def initial_state(rng):
    """One environment's reset state, drawn as gymnasium does: float64 draws rounded to float32.

    Kept float32 on purpose: gymnasium's first observation takes cos/sin of the float32 state
    (float32 maths, not float64 then rounded; the two differ in ~0.1% of draws).
    """
    return rng.uniform(low=RESET_LOW, high=RESET_HIGH, size=(4,)).astype(np.float32)


def observation(state):
    """float32 observation [N, 6] from states [N, 4] (cos/sin taken in the state's dtype)."""
    theta1, theta2, dtheta1, dtheta2 = state.T
    return np.stack(
        (np.cos(theta1), np.sin(theta1), np.cos(theta2), np.sin(theta2), dtheta1, dtheta2),
        axis=1,
    ).astype(np.float32)


def _dsdt(s, torque, params):
    """Time derivative of states [N, 4] under elbow torques [N] ("book" dynamics).

    ``params`` holds link 1's length, centre of mass and moment of inertia [N]; link masses and
    link 2's centre of mass and moment of inertia are optional (gymnasium's constants when absent,
    the same numbers: rsrl_env_node.env_kinds sets them for perturbed masses and link 2's length).
    """
    m1, m2 = params.get("link_mass_1", LINK_MASS_1), params.get("link_mass_2", LINK_MASS_2)
    l1 = params["link_length_1"]
    lc1 = params["link_com_pos_1"]
    lc2 = params.get("link_com_pos_2", LINK_COM_POS_2)
    I1 = params["link_moi_1"]
    I2 = params.get("link_moi_2", LINK_MOI)
    g = GRAVITY
    a = torque
    theta1, theta2, dtheta1, dtheta2 = s.T
    cos2, sin2 = np.cos(theta2), np.sin(theta2)  # gymnasium recomputes these; same values
    # d1, d2: entries of the mass matrix; phi1, phi2: gravity and Coriolis/centrifugal terms.
    d1 = m1 * lc1**2 + m2 * (l1**2 + lc2**2 + 2 * l1 * lc2 * cos2) + I1 + I2
    d2 = m2 * (lc2**2 + l1 * lc2 * cos2) + I2
    phi2 = m2 * lc2 * g * np.cos(theta1 + theta2 - pi / 2.0)
    phi1 = (
        -m2 * l1 * lc2 * dtheta2**2 * sin2
        - 2 * m2 * l1 * lc2 * dtheta2 * dtheta1 * sin2
        + (m1 * lc1 + m2 * l1) * g * np.cos(theta1 - pi / 2)
        + phi2
    )
    # The "book" / Java form keeps the m2 l1 lc2 dtheta1^2 sin(theta2) term the NIPS paper drops.
    ddtheta2 = (
        a + d2 / d1 * phi1 - m2 * l1 * lc2 * dtheta1**2 * sin2 - phi2
    ) / (m2 * lc2**2 + I2 - d2**2 / d1)
    ddtheta1 = -(d2 * ddtheta2 + phi1) / d1
    return np.stack((dtheta1, dtheta2, ddtheta1, ddtheta2), axis=1)


def _wrap(x, m, M):
    """Wrap x into [m, M] by whole turns, one turn at a time like gymnasium's ``wrap``.

    Repeated subtraction (not a modulo) so the rounding is gymnasium's; non-finite values are
    left alone (gymnasium's while loop would never end on inf).
    """
    diff = M - m
    finite = np.isfinite(x)
    while True:
        above = finite & (x > M)
        if not above.any():
            break
        x = np.where(above, x - diff, x)
    while True:
        below = finite & (x < m)
        if not below.any():
            break
        x = np.where(below, x + diff, x)
    return x


def step(state, actions, params):
    """Advance states [N, 4] by one DT with integer actions [N]. Returns (new_state, terminated)."""
    torque = AVAIL_TORQUE[actions]
    # gymnasium integrates the state augmented with the torque (derivative 0, so it stays put);
    # carrying the torque separately is the same arithmetic. Its rk4 gets t = [0, dt].
    dt = DT - 0
    dt2 = dt / 2.0
    y0 = state
    k1 = _dsdt(y0, torque, params)
    k2 = _dsdt(y0 + dt2 * k1, torque, params)
    k3 = _dsdt(y0 + dt2 * k2, torque, params)
    k4 = _dsdt(y0 + dt * k3, torque, params)
    ns = y0 + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)

    ns[:, 0] = _wrap(ns[:, 0], -pi, pi)
    ns[:, 1] = _wrap(ns[:, 1], -pi, pi)
    ns[:, 2] = np.minimum(np.maximum(ns[:, 2], -MAX_VEL_1), MAX_VEL_1)
    ns[:, 3] = np.minimum(np.maximum(ns[:, 3], -MAX_VEL_2), MAX_VEL_2)
    # Goal: the tip more than one link length above the pivot (unit links, in angles).
    terminated = -np.cos(ns[:, 0]) - np.cos(ns[:, 1] + ns[:, 0]) > 1.0
    return ns, terminated


def reward(terminated, terminated_before):
    """-1 per step, 0 on a terminal step (gymnasium's Acrobot has no memory of past terminals)."""
    del terminated_before
    return np.where(terminated, 0.0, -1.0)
