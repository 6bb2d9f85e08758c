"""gymnasium's MuJoCo v5 tasks, N at once, with named physical parameters (no rclpy).

The physics is gymnasium's and MuJoCo's, untouched: environment i is its own
``gym.make("<Task>-v5").unwrapped`` (own MjModel and MjData), stepped with gymnasium's
``step()``, so observations, rewards and terminations equal gymnasium's bit for bit for the same
seed and actions. One model per environment is what lets each environment carry its own
masses, gravity, damping and friction.

Parameters (rsrl_common.env_spec names them, with units and ranges) are written into that
environment's MjModel just before its reset, never mid-episode:
- ``<body>_mass``: ``body_mass`` of the body, and its ``body_inertia`` scaled by the same factor
  (same shape, denser material); then ``mj_setConst`` recomputes what MuJoCo derives from masses
  (subtree masses, the constraint solver's inverse weights);
- ``gravity``: ``opt.gravity[2] = -value`` (the other components as the XML has them);
- ``damping``: ``dof_damping`` of the damped joints (one value, as the XML's default class sets it);
- ``friction``: InvertedPendulum: ``dof_frictionloss`` of the slider (the model has no contacts);
  Hopper: ``geom_friction[foot_geom, 0]`` (sliding friction of the foot).
Values are always computed from the model's compiled (nominal) arrays, so setting a parameter
back to nominal restores the model exactly.
"""
from __future__ import annotations

import gymnasium as gym
import mujoco

from rsrl_common.env_spec import ALL_ENV_SPECS, MUJOCO_KINDS

# parameter name -> what it changes in the model, per kind
MASS_BODIES = {
    "InvertedPendulum": {"pole_mass": "pole", "cart_mass": "cart"},
    "InvertedDoublePendulum": {"pole_mass": "pole", "pole2_mass": "pole2", "cart_mass": "cart"},
    "Hopper": {"torso_mass": "torso", "thigh_mass": "thigh", "leg_mass": "leg", "foot_mass": "foot"},
}
DAMPED_JOINTS = {
    "InvertedPendulum": ("slider", "hinge"),
    "InvertedDoublePendulum": ("slider", "hinge", "hinge2"),
    "Hopper": ("thigh_joint", "leg_joint", "foot_joint"),
}
FRICTION_LOSS_JOINTS = {"InvertedPendulum": ("slider",)}   # dry friction of a joint (N)
FRICTION_GEOMS = {"Hopper": ("foot_geom",)}                  # sliding friction coefficient


class ModelParameters:
    """Writes named parameter values into one environment's MjModel (from its nominal arrays)."""

    def __init__(self, kind: str, model: mujoco.MjModel):
        if kind not in MUJOCO_KINDS:
            raise ValueError(f"{kind!r} is not a MuJoCo task; expected one of {list(MUJOCO_KINDS)}")
        self.kind, self.model = kind, model
        self.spec = ALL_ENV_SPECS[kind]
        self._body = {name: model.body(body).id for name, body in MASS_BODIES[kind].items()}
        self._damped = [model.jnt_dofadr[model.joint(j).id] for j in DAMPED_JOINTS[kind]]
        self._frictionloss = [model.jnt_dofadr[model.joint(j).id] for j in FRICTION_LOSS_JOINTS.get(kind, ())]
        self._friction_geoms = [model.geom(g).id for g in FRICTION_GEOMS.get(kind, ())]
        self._nominal_mass = model.body_mass.copy()
        self._nominal_inertia = model.body_inertia.copy()
        self._applied = self.spec.nominal_parameters()   # what the model holds now

    def read(self) -> dict[str, float]:
        """The values the model holds, read back from the model itself."""
        m = self.model
        values = {name: float(m.body_mass[b]) for name, b in self._body.items()}
        values["gravity"] = float(-m.opt.gravity[2])
        if "damping" in self.spec.parameter_names:
            values["damping"] = float(m.dof_damping[self._damped[0]])
        if self._frictionloss:
            values["friction"] = float(m.dof_frictionloss[self._frictionloss[0]])
        if self._friction_geoms:
            values["friction"] = float(m.geom_friction[self._friction_geoms[0], 0])
        return values

    def write(self, values: dict[str, float], data: mujoco.MjData) -> None:
        """Set every parameter in ``values`` (already validated); ``data`` is the model's data."""
        changed = {name: v for name, v in values.items() if self._applied.get(name) != v}
        if not changed:
            return
        m = self.model
        masses_changed = False
        for name, value in changed.items():
            if name in self._body:
                b = self._body[name]
                m.body_mass[b] = value
                m.body_inertia[b] = self._nominal_inertia[b] * (value / self._nominal_mass[b])
                masses_changed = True
            elif name == "gravity":
                m.opt.gravity[2] = -value
            elif name == "damping":
                m.dof_damping[self._damped] = value
            elif name == "friction" and self._frictionloss:
                m.dof_frictionloss[self._frictionloss] = value
            elif name == "friction" and self._friction_geoms:
                m.geom_friction[self._friction_geoms, 0] = value
            else:
                raise KeyError(f"{self.kind} has no physical parameter {name!r}")
            self._applied[name] = value
        if masses_changed:
            mujoco.mj_setConst(m, data)


def make_task(kind: str):
    """One gymnasium MuJoCo environment of ``kind``, unwrapped (its TimeLimit is the caller's)."""
    spec = ALL_ENV_SPECS[kind]
    return gym.make(spec.gym_id).unwrapped
