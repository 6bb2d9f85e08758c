"""Where the parts of Pendulum and of the MuJoCo tasks are, in metres, and how to log them to Rerun.

Pure numpy geometry (like rsrl_bringup.drawing for CartPole and Acrobot); the ``log_*`` functions
take the ``rerun`` module and a recording so this module imports neither rerun nor mujoco.

Pendulum (gymnasium ``classic_control/pendulum.py``, ``render``)
    World frame x right, y up; the pivot at the origin; gymnasium frames +-2.2 m. theta = 0 is
    upright and theta grows counter-clockwise (gymnasium rotates the rod by theta + pi/2 from +x,
    then flips its picture so y points up)::

        tip = (-l sin(theta), l cos(theta))

    gymnasium draws the rod 1 m long (it never changes l) and 0.2 m wide, a black axle of radius
    0.05 m, and the torque as a curved arrow whose size grows with |u| (counter-clockwise for
    u > 0). Here the rod is drawn with the length in force, so a perturbed l shows. Rerun's 2D
    view has y pointing DOWN: rsrl_bringup.drawing.to_view maps world points into it.

MuJoCo tasks (InvertedPendulum, InvertedDoublePendulum, Hopper)
    Every geom of the model is drawn as what it is (capsule, box, sphere, cylinder, plane as a
    thin box) at its world pose, computed from the recorded body poses ``xpos`` [B, 3] and
    ``xquat`` [B, 4] (w, x, y, z, as MuJoCo) and the geom's pose in its body (``geom_pos``,
    ``geom_quat``): ``p = xpos[b] + R(xquat[b]) geom_pos``, ``q = xquat[b] * geom_quat``.
    A MuJoCo capsule's ``size`` is (radius, half-length along its z); Rerun's Capsules3D runs
    from its translation along +z, so the translation is the centre minus R (0, 0, half-length).
    World z is up (log ``rr.ViewCoordinates.RIGHT_HAND_Z_UP`` on the root, see ``log_mujoco_scene``).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Tuple

import numpy as np

from rsrl_bringup.drawing import to_view

# --- Pendulum, gymnasium's sizes (500 px for 4.4 m) ---------------------------------------------
PENDULUM_BOUND = 2.2  # m: gymnasium's picture spans [-2.2, 2.2] on both axes
PENDULUM_ROD_WIDTH = 0.2  # m
PENDULUM_AXLE_RADIUS = 0.05  # m
PENDULUM_MAX_TORQUE = 2.0  # N m: the torque arrow's full size
PENDULUM_ROD_COLOUR = (204, 77, 77)  # gymnasium's rod colour
PENDULUM_AXLE_COLOUR = (120, 120, 120)  # gymnasium draws it black: a mid-tone reads on both themes
PENDULUM_TORQUE_COLOUR = (200, 200, 200)

# MuJoCo geom types (mujoco.mjtGeom), as numbers so that drawing needs no mujoco import
GEOM_PLANE, GEOM_SPHERE, GEOM_CAPSULE, GEOM_ELLIPSOID, GEOM_CYLINDER, GEOM_BOX = 0, 2, 3, 4, 5, 6


def pendulum_angle(observation) -> np.ndarray:
    """theta [rad] from Pendulum observations [..., 3] (cos theta, sin theta, theta_dot)."""
    obs = np.asarray(observation, dtype=np.float64)
    return np.arctan2(obs[..., 1], obs[..., 0])


def pendulum_points(theta, length=1.0) -> Tuple[np.ndarray, np.ndarray]:
    """(pivot, tip), each [..., 2] in world metres (y up), see the module docstring."""
    theta, length = np.broadcast_arrays(np.asarray(theta, dtype=np.float64), np.asarray(length, dtype=np.float64))
    tip = np.stack([-length * np.sin(theta), length * np.cos(theta)], axis=-1)
    return np.zeros_like(tip), tip


def pendulum_torque_arrow(torque, max_torque=PENDULUM_MAX_TORQUE, points=24) -> np.ndarray:
    """A curved arrow around the pivot for a torque (N m): [points + 3, 2] world metres (y up).

    A 3/4 turn of radius 0.5 m x |u| / max_torque (gymnasium's arrow picture is |u| / 2 m wide),
    counter-clockwise for u > 0 (gymnasium's sign), ending in a two-stroke arrow head (the
    polyline returns to the tip in between).
    Zero torque gives an empty array.
    """
    u = float(torque)
    if u == 0.0:
        return np.zeros((0, 2))
    radius = 0.5 * min(abs(u), max_torque) / max_torque
    sign = 1.0 if u > 0 else -1.0
    start = np.pi / 2 + sign * np.pi / 4  # the open quarter sits under the rod's upright position
    angles = start + sign * np.linspace(0.0, 1.5 * np.pi, points)
    arc = radius * np.stack([np.cos(angles), np.sin(angles)], axis=-1)
    tip, heading = arc[-1], sign * np.array([-np.sin(angles[-1]), np.cos(angles[-1])])
    side = np.array([-heading[1], heading[0]])
    head = 0.35 * radius
    return np.vstack([arc, tip - head * heading + head * side, tip, tip - head * heading - head * side])


def log_pendulum(rec, rr, path: str, theta: float, length: float = 1.0, torque: float = 0.0,
                 caption: str | None = None) -> None:
    """Log one Pendulum picture under ``path`` (Rerun 2D, through to_view: right way up)."""
    pivot, tip = pendulum_points(theta, length)
    rec.log(f"{path}/rod", rr.LineStrips2D([to_view([pivot, tip])], radii=[PENDULUM_ROD_WIDTH / 2],
                                           colors=[PENDULUM_ROD_COLOUR], draw_order=2.0))
    rec.log(f"{path}/axle", rr.Points2D(to_view([pivot]), radii=[PENDULUM_AXLE_RADIUS],
                                        colors=[PENDULUM_AXLE_COLOUR], draw_order=3.0))
    arrow = pendulum_torque_arrow(torque)
    rec.log(f"{path}/torque", rr.LineStrips2D([to_view(arrow)] if len(arrow) else [], radii=[0.015],
                                              colors=[PENDULUM_TORQUE_COLOUR], draw_order=4.0))
    if caption is not None:
        rec.log(f"{path}/caption", rr.Points2D(to_view([[0.0, -PENDULUM_BOUND + 0.2]]), radii=[0.001],
                                               labels=[caption], show_labels=True))


def log_pendulum_bounds(rec, rr, path: str) -> None:
    """gymnasium's frame (+-2.2 m) as four invisible corners, so the view frames it as gymnasium."""
    b = PENDULUM_BOUND
    rec.log(f"{path}/frame", rr.Points2D(to_view([[-b, -b], [b, -b], [-b, b], [b, b]]), radii=[0.001]),
            static=True)


# --- MuJoCo ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class Geoms:
    """What drawing needs of a model's geoms (arrays over geoms G, from ``geoms_of(model)``)."""
    names: tuple[str, ...]
    types: np.ndarray        # [G] mjtGeom numbers
    sizes: np.ndarray        # [G, 3] MuJoCo's size (radius / half-lengths)
    bodies: np.ndarray       # [G] body id
    local_pos: np.ndarray    # [G, 3] in the body frame
    local_quat: np.ndarray   # [G, 4] (w, x, y, z) in the body frame
    rgba: np.ndarray         # [G, 4] 0..1


def geoms_of(model) -> Geoms:
    """The geoms of a ``mujoco.MjModel`` (copies: the drawing never touches the model)."""
    return Geoms(names=tuple(model.geom(g).name for g in range(model.ngeom)),
                 types=model.geom_type.copy(), sizes=model.geom_size.copy(),
                 bodies=model.geom_bodyid.copy(), local_pos=model.geom_pos.copy(),
                 local_quat=model.geom_quat.copy(), rgba=model.geom_rgba.copy())


def quat_multiply(a, b) -> np.ndarray:
    """Hamilton product a * b of quaternions [..., 4] (w, x, y, z)."""
    aw, ax, ay, az = np.moveaxis(np.asarray(a, dtype=np.float64), -1, 0)
    bw, bx, by, bz = np.moveaxis(np.asarray(b, dtype=np.float64), -1, 0)
    return np.stack([aw * bw - ax * bx - ay * by - az * bz,
                     aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw], axis=-1)


def quat_to_matrix(q) -> np.ndarray:
    """Rotation matrices [..., 3, 3] of unit quaternions [..., 4] (w, x, y, z)."""
    q = np.asarray(q, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = np.moveaxis(q, -1, 0)
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], axis=-1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], axis=-1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], axis=-1),
    ], axis=-2)


def geom_poses(geoms: Geoms, xpos, xquat) -> Tuple[np.ndarray, np.ndarray]:
    """World centres [G, 3] and orientations [G, 4] (w, x, y, z) of every geom from body poses."""
    xpos, xquat = np.asarray(xpos, dtype=np.float64), np.asarray(xquat, dtype=np.float64)
    body_pos, body_quat = xpos[geoms.bodies], xquat[geoms.bodies]
    centres = body_pos + np.einsum("gij,gj->gi", quat_to_matrix(body_quat), geoms.local_pos)
    return centres, quat_multiply(body_quat, geoms.local_quat)


def capsule_ends(geoms: Geoms, centres, quats) -> Tuple[np.ndarray, np.ndarray]:
    """For Rerun's Capsules3D: (start point [G, 3], length [G]) of every geom as a capsule."""
    axis = quat_to_matrix(quats)[..., :, 2]   # the geom's z axis in the world
    half = geoms.sizes[:, 1]
    return np.asarray(centres) - axis * half[:, None], 2.0 * half


def _xyzw(quats) -> np.ndarray:
    return np.asarray(quats)[..., [1, 2, 3, 0]]


def log_mujoco_scene(rec, rr, path: str) -> None:
    """The static parts: z up, so the bodies stand the right way up in the 3D view."""
    rec.log(path, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)


def log_mujoco(rec, rr, path: str, geoms: Geoms, xpos, xquat, plane_half_size: float = 1.5,
               plane_centre=None) -> None:
    """Log every geom at the pose the body poses give (see the module docstring).

    Planes (infinite floors in MuJoCo) are drawn as thin boxes ``plane_half_size`` m around
    ``plane_centre`` (default: under the first moving body), so the view frames the robot.
    """
    centres, quats = geom_poses(geoms, xpos, xquat)
    colours = np.clip(np.round(geoms.rgba * 255), 0, 255).astype(np.uint8)
    kinds = geoms.types

    capsule = kinds == GEOM_CAPSULE
    if capsule.any():
        start, length = capsule_ends(geoms, centres, quats)
        rec.log(f"{path}/capsules", rr.Capsules3D(
            lengths=length[capsule], radii=geoms.sizes[capsule, 0], translations=start[capsule],
            quaternions=_xyzw(quats[capsule]), colors=colours[capsule],
            labels=[n for n, c in zip(geoms.names, capsule) if c], show_labels=False, fill_mode="solid"))
    box = kinds == GEOM_BOX
    if box.any():
        rec.log(f"{path}/boxes", rr.Boxes3D(half_sizes=geoms.sizes[box], centers=centres[box],
                                            quaternions=_xyzw(quats[box]), colors=colours[box],
                                            fill_mode="solid"))
    ball = (kinds == GEOM_SPHERE) | (kinds == GEOM_ELLIPSOID)
    if ball.any():
        half = np.where((kinds[ball] == GEOM_SPHERE)[:, None], geoms.sizes[ball, :1], geoms.sizes[ball])
        rec.log(f"{path}/ellipsoids", rr.Ellipsoids3D(half_sizes=half, centers=centres[ball],
                                                      quaternions=_xyzw(quats[ball]), colors=colours[ball],
                                                      fill_mode="solid"))
    cylinder = kinds == GEOM_CYLINDER
    if cylinder.any():
        rec.log(f"{path}/cylinders", rr.Cylinders3D(lengths=2 * geoms.sizes[cylinder, 1],
                                                    radii=geoms.sizes[cylinder, 0], centers=centres[cylinder],
                                                    quaternions=_xyzw(quats[cylinder]), colors=colours[cylinder],
                                                    fill_mode="solid"))
    plane = kinds == GEOM_PLANE
    if plane.any():
        xpos = np.asarray(xpos, dtype=np.float64)
        around = xpos[1] if plane_centre is None and len(xpos) > 1 else np.zeros(3)
        around = np.asarray(around if plane_centre is None else plane_centre, dtype=np.float64)
        floor_centres = centres[plane].copy()
        floor_centres[:, :2] = around[:2]
        n = int(plane.sum())
        rec.log(f"{path}/planes", rr.Boxes3D(
            half_sizes=np.tile([plane_half_size, plane_half_size, 0.002], (n, 1)),
            centers=floor_centres - [0.0, 0.0, 0.002], quaternions=_xyzw(quats[plane]),
            colors=colours[plane], fill_mode="solid"))


# --- from a recorded observation back to the pose ---------------------------------------------
MUJOCO_STEP_SECONDS = {"InvertedPendulum": 0.04, "InvertedDoublePendulum": 0.05, "Hopper": 0.008}


def qpos_from_observation(kind: str, observations, steps=None) -> np.ndarray:
    """The joint positions qpos [T, nq] of a MuJoCo task from its recorded (gymnasium v5)
    observations [T, D], to draw the bodies where they were.

    InvertedPendulum's observation starts with qpos itself (slider, hinge);
    InvertedDoublePendulum's is (slider, sin, sin, cos, cos, ...): the hinges are atan2 of
    them. Hopper's leaves out rootx (gymnasium's exclude_current_positions_from_observation):
    it is integrated from the recorded x velocity (observation[5], qvel[0]) over the 0.008 s
    steps, starting at 0 at every step 0 in ``steps`` (an episode's reset), so the x drawn is
    an estimate: gymnasium's reset noise on rootx (up to 5 mm) is not observed, and the
    rectangle rule drifts by millimetres over an episode that falls (qvel is clipped at +-10 m/s).
    """
    obs = np.asarray(observations, dtype=np.float64)
    if kind == "InvertedPendulum":
        return obs[:, :2].copy()
    if kind == "InvertedDoublePendulum":
        return np.stack([obs[:, 0], np.arctan2(obs[:, 1], obs[:, 3]), np.arctan2(obs[:, 2], obs[:, 4])], axis=1)
    if kind == "Hopper":
        steps = np.zeros(len(obs), dtype=np.int64) if steps is None else np.asarray(steps)
        x = np.zeros(len(obs))
        for i in range(1, len(obs)):
            x[i] = 0.0 if steps[i] == 0 else x[i - 1] + obs[i, 5] * MUJOCO_STEP_SECONDS["Hopper"]
        return np.concatenate([x[:, None], obs[:, :5]], axis=1)
    raise ValueError(f"{kind!r} is not a MuJoCo task")


def pendulum_extent(max_length: float) -> float:
    """Half the side of the square the Pendulum view frames: gymnasium's 2.2 m, or more for a
    longer rod (the caption sits just below the rod's reach)."""
    return max(PENDULUM_BOUND, float(max_length) + 0.5)


def _groups(geoms: Geoms) -> dict:
    """Which geoms each entity of log_mujoco_static / log_mujoco_columns draws."""
    kinds = geoms.types
    return {"capsules": kinds == GEOM_CAPSULE, "boxes": kinds == GEOM_BOX,
            "ellipsoids": (kinds == GEOM_SPHERE) | (kinds == GEOM_ELLIPSOID),
            "cylinders": kinds == GEOM_CYLINDER}


def log_mujoco_static(rec, rr, path: str, geoms: Geoms, floor_centre=(0.0, 0.0), floor_half_size: float = 1.5) -> None:
    """For a replay (many poses, log_mujoco_columns): z up, the fill mode of the moving geoms
    and the floor planes as one static thin box around ``floor_centre``. The sizes and colours
    go with every pose (log_mujoco_columns): logged static, they would draw every geom at the
    origin before the first recorded step."""
    log_mujoco_scene(rec, rr, path)
    archetypes = {"capsules": rr.Capsules3D, "boxes": rr.Boxes3D, "ellipsoids": rr.Ellipsoids3D,
                  "cylinders": rr.Cylinders3D}
    for name, m in _groups(geoms).items():
        if m.any():
            rec.log(f"{path}/{name}", archetypes[name].from_fields(fill_mode="solid"), static=True)
    colours = np.clip(np.round(geoms.rgba * 255), 0, 255).astype(np.uint8)
    plane = geoms.types == GEOM_PLANE
    if plane.any():
        n = int(plane.sum())
        centres = np.tile([float(floor_centre[0]), float(floor_centre[1]), -0.002], (n, 1))
        rec.log(f"{path}/planes", rr.Boxes3D(half_sizes=np.tile([floor_half_size, floor_half_size, 0.002], (n, 1)),
                                             centers=centres, colors=colours[plane], fill_mode="solid"),
                static=True)


def log_mujoco_columns(rec, rr, path: str, geoms: Geoms, xpos, xquat, indexes) -> None:
    """Every moving geom at R recorded poses at once (``xpos`` [R, B, 3], ``xquat`` [R, B, 4],
    ``indexes`` the R rows' rr.TimeColumns): one send per entity, G instances per row with
    their sizes and colours (the fill mode: log_mujoco_static)."""
    xpos, xquat = np.asarray(xpos, dtype=np.float64), np.asarray(xquat, dtype=np.float64)
    rows = len(xpos)
    poses = [geom_poses(geoms, p, q) for p, q in zip(xpos, xquat)]
    centres = np.stack([c for c, _ in poses]) if poses else np.zeros((0, len(geoms.types), 3))
    quats = np.stack([q for _, q in poses]) if poses else np.zeros((0, len(geoms.types), 4))
    for name, m in _groups(geoms).items():
        n = int(m.sum())
        if not n:
            continue
        c, q = centres[:, m].reshape(-1, 3), quats[:, m].reshape(-1, 4)
        sizes = np.tile(geoms.sizes[m], (rows, 1))
        colours = np.tile(np.clip(np.round(geoms.rgba[m] * 255), 0, 255).astype(np.uint8), (rows, 1))
        if name == "capsules":
            axis = quat_to_matrix(q)[..., :, 2]
            columns = rr.Capsules3D.columns(translations=c - axis * sizes[:, 1:2], quaternions=_xyzw(q),
                                            lengths=2.0 * sizes[:, 1], radii=sizes[:, 0], colors=colours)
        elif name == "boxes":
            columns = rr.Boxes3D.columns(centers=c, quaternions=_xyzw(q), half_sizes=sizes, colors=colours)
        elif name == "ellipsoids":
            sphere = np.tile(geoms.types[m] == GEOM_SPHERE, rows)[:, None]
            columns = rr.Ellipsoids3D.columns(centers=c, quaternions=_xyzw(q), colors=colours,
                                              half_sizes=np.where(sphere, sizes[:, :1], sizes))
        else:
            columns = rr.Cylinders3D.columns(centers=c, quaternions=_xyzw(q), lengths=2 * sizes[:, 1],
                                             radii=sizes[:, 0], colors=colours)
        rec.send_columns(f"{path}/{name}", indexes=indexes, columns=columns.partition([n] * rows))
