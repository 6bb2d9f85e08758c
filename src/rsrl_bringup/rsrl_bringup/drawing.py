"""Where the parts of CartPole and Acrobot are, in metres, as gymnasium draws them (no rerun).

Pure numpy geometry for the Rerun replay (and anything else that wants to draw a recorded
state). Every function is vectorised: scalars or arrays of N states in, arrays of N points out
(last axis = (x, y)). The frame is gymnasium's picture in world units: x to the right, y up.
Rerun's 2D view has its y axis pointing DOWN (the image convention): :func:`to_view` maps world
points into it, or the pole would hang below the cart.

CartPole (gymnasium ``classic_control/cartpole.py``, ``render``)
    The screen is 600 px wide for a world of width ``2 * x_threshold`` = 4.8 m: 125 px per metre.
    The track line is at the height of the cart's centre (``carty``), here y = 0. The cart is a
    50 x 30 px box (0.40 x 0.24 m) centred at (x, 0). The pole pivots on the axle, a quarter of
    the cart's height (7.5 px = 0.06 m) above the centre, and is ``2 * length`` long: gymnasium's
    ``length`` is the HALF pole length (pivot -> centre of mass), and so is
    EnvStep.pole_length. theta = 0 is upright, positive theta leans right (towards +x)::

        pivot = (x, AXLE_HEIGHT)
        tip   = (x + 2 l sin(theta), AXLE_HEIGHT + 2 l cos(theta))

Acrobot (gymnasium ``classic_control/acrobot.py``, ``render``)
    The fixed joint is the origin; theta1 = 0 hangs straight down, theta2 is relative to link 1,
    and gymnasium draws link 1 ``LINK_LENGTH_1`` long (the perturbed length, EnvStep.pole_length)
    and link 2 ``LINK_LENGTH_2`` = 1 m long::

        elbow = (l1 sin(theta1), -l1 cos(theta1))
        tip   = elbow + (l2 sin(theta1 + theta2), -l2 cos(theta1 + theta2))

    The goal line is drawn at y = 1 m (from x = -2.2 to 2.2), whatever l1 is: the task's goal is
    gymnasium's angle test ``-cos t1 - cos(t1 + t2) > 1``, which is "tip above 1 m" only at the
    nominal l1 = l2 = 1 m.
"""
from __future__ import annotations

from typing import Tuple

import numpy as np

# --- CartPole, gymnasium's pixel sizes / 125 px per metre ------------------------------------
CARTPOLE_PX_PER_M = 600 / (2 * 2.4)  # screen_width / world_width
CART_WIDTH = 50.0 / CARTPOLE_PX_PER_M  # 0.40 m
CART_HEIGHT = 30.0 / CARTPOLE_PX_PER_M  # 0.24 m
AXLE_HEIGHT = CART_HEIGHT / 4.0  # 0.06 m: the pivot, above the cart's centre (gymnasium's axleoffset)
POLE_WIDTH = 10.0 / CARTPOLE_PX_PER_M  # 0.08 m
TRACK_HALF_WIDTH = 2.4  # m: x_threshold, the edges of gymnasium's screen (and of the episode)

# --- Acrobot ------------------------------------------------------------------------------------
ACROBOT_LINK_LENGTH_2 = 1.0  # m, gymnasium's LINK_LENGTH_2 (never perturbed)
ACROBOT_LINK_WIDTH = 0.2  # m: gymnasium draws links 0.1 * scale either side of the centre line
ACROBOT_JOINT_RADIUS = 0.1  # m
ACROBOT_GOAL_HEIGHT = 1.0  # m
ACROBOT_GOAL_HALF_WIDTH = 2.2  # m


def cartpole_state(observation) -> Tuple[np.ndarray, np.ndarray]:
    """(cart position x [m], pole angle theta [rad]) from CartPole observations [..., 4]."""
    obs = np.asarray(observation, dtype=np.float64)
    return obs[..., 0], obs[..., 2]


def acrobot_angles(observation) -> Tuple[np.ndarray, np.ndarray]:
    """(theta1, theta2) [rad] from Acrobot observations [..., 6] (cos t1, sin t1, cos t2, sin t2, ...)."""
    obs = np.asarray(observation, dtype=np.float64)
    return np.arctan2(obs[..., 1], obs[..., 0]), np.arctan2(obs[..., 3], obs[..., 2])


def cartpole_points(x, theta, half_length) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(cart centre, pole pivot, pole tip), each [..., 2] in metres (see the module docstring).

    ``half_length`` is gymnasium's ``length`` (EnvStep.pole_length): the drawn pole is twice it.
    """
    x, theta, length = np.broadcast_arrays(*(np.asarray(v, dtype=np.float64)
                                             for v in (x, theta, half_length)))
    zeros = np.zeros_like(x)
    centre = np.stack([x, zeros], axis=-1)
    pivot = np.stack([x, zeros + AXLE_HEIGHT], axis=-1)
    tip = np.stack([x + 2.0 * length * np.sin(theta),
                    AXLE_HEIGHT + 2.0 * length * np.cos(theta)], axis=-1)
    return centre, pivot, tip


def acrobot_points(theta1, theta2, link_length_1,
                   link_length_2=ACROBOT_LINK_LENGTH_2) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(fixed joint, elbow, tip), each [..., 2] in metres (see the module docstring)."""
    t1, t2, l1, l2 = np.broadcast_arrays(*(np.asarray(v, dtype=np.float64)
                                           for v in (theta1, theta2, link_length_1, link_length_2)))
    base = np.zeros(t1.shape + (2,))
    elbow = np.stack([l1 * np.sin(t1), -l1 * np.cos(t1)], axis=-1)
    tip = elbow + np.stack([l2 * np.sin(t1 + t2), -l2 * np.cos(t1 + t2)], axis=-1)
    return base, elbow, tip


CAPTION_DEPTH = 0.45  # m below the track: where the replay writes its caption (nothing moves there)


def to_view(points) -> np.ndarray:
    """World points [..., 2] (y up) -> Rerun 2D view coordinates (y down): (x, -y)."""
    out = np.array(points, dtype=np.float64, copy=True)
    out[..., 1] *= -1.0
    return out


def view_range(y_range: Tuple[float, float]) -> Tuple[float, float]:
    """A world (y_min, y_max) as the view's y range (y down)."""
    return (-float(y_range[1]), -float(y_range[0]))


def cartpole_extent(max_half_length: float) -> Tuple[Tuple[float, float], Tuple[float, float]]:
    """World ((x_min, x_max), (y_min, y_max)) that holds the track, a pole of that half length
    (upright or fallen) and the caption below the track."""
    reach = 2.0 * float(max_half_length) + AXLE_HEIGHT + POLE_WIDTH
    return ((-TRACK_HALF_WIDTH, TRACK_HALF_WIDTH),
            (-(CAPTION_DEPTH + 0.2), max(CART_HEIGHT, reach)))


def acrobot_extent(link_length_1: float,
                   link_length_2: float = ACROBOT_LINK_LENGTH_2) -> Tuple[Tuple[float, float], Tuple[float, float]]:
    """((x_min, x_max), (y_min, y_max)) as gymnasium frames it: +-(l1 + l2 + 0.2) m."""
    bound = float(link_length_1) + float(link_length_2) + 0.2
    return (-bound, bound), (-bound, bound)
