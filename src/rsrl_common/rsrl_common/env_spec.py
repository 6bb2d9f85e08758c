"""The facts about each environment kind, written once (pure Python, no rclpy).

The env node's physics, its parameter ranges and defaults, the agent's network sizes and the
command line's choices all read them from here.

Two dictionaries:
- ``ALL_ENV_SPECS``: every kind the environment cores simulate (``rsrl_env_node.env_kinds``):
  CartPole, Acrobot (discrete actions), Pendulum and the MuJoCo tasks InvertedPendulum,
  InvertedDoublePendulum, Hopper (continuous actions).
- ``ENV_SPECS`` / ``ENV_KINDS``: the discrete-action kinds the agent node, the evaluator's sweep
  and the command line offer today; a kind joins them once the algorithms act in it. The env node
  and rsrl_gym host every kind of ``ALL_ENV_SPECS`` (continuous actions in Action.action_values).

Each kind declares its perturbable physical parameters (``PhysicalParameter``: name, SI unit,
nominal value, valid range, description). A change is applied at each environment's next reset,
never mid-episode; ``EnvSpec.check_parameter`` gives the one-phrase reason a value is refused.
"""
from __future__ import annotations

import math
import numbers
from dataclasses import dataclass


@dataclass(frozen=True)
class PhysicalParameter:
    """One perturbable physical quantity of an environment kind."""
    name: str                             # as the node parameter and the episode summary name it
    unit: str                             # SI unit ("" when dimensionless)
    nominal: float                        # gymnasium's value
    valid_range: tuple[float, float]      # [low, high], both accepted
    description: str

    def summary(self) -> str:
        """One line for a parameter descriptor: what it is, unit, nominal, when it applies."""
        unit = f" {self.unit}" if self.unit else ""
        return (f"{self.description[0].upper()}{self.description[1:]} [{self.unit or 'dimensionless'}]; "
                f"nominal {self.nominal:.6g}{unit}. Applied at each environment's next reset.")

    def check(self, value) -> str | None:
        """None if ``value`` is acceptable, else the reason (one phrase). Integers are numbers."""
        unit = f" {self.unit}" if self.unit else ""
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            return f"{self.name} must be a number{' in ' + self.unit if self.unit else ''}, " \
                   f"got {type(value).__name__} {value!r}"
        value = float(value)
        if math.isnan(value):
            return f"{self.name} must be a number, got NaN"
        if math.isinf(value):
            return f"{self.name} must be finite, got {value}"
        low, high = self.valid_range
        if not low <= value <= high:
            return f"{self.name} {value:g}{unit} is outside the valid range [{low:g}, {high:g}]{unit}"
        return None


@dataclass(frozen=True)
class EnvSpec:
    kind: str
    observation_size: int
    num_actions: int             # discrete kinds: how many actions; continuous kinds: 0
    nominal_length: float | None     # m: CartPole's half-length `length`, Acrobot's LINK_LENGTH_1,
    #                                  Pendulum's l; None for kinds without a pole-length sweep
    length_range: tuple[float, float] | None   # m: the pole lengths the physics accepts
    physical_rate_hz: float      # 1 / time between environment steps (integration step x frame skip)
    joints: tuple[str, ...]      # sensor_msgs/JointState names, in order
    # Discrete kinds: per action, the force [N] / torque [N m] on each joint.
    # Continuous kinds: per action dimension, the effort on each joint per unit of action
    # (effort = action @ action_effort, after clipping the action to its bounds).
    action_effort: tuple[tuple[float, ...], ...]
    # --- added for continuous control and named parameters (defaults keep the old specs valid) ---
    action_low: tuple[float, ...] = ()     # continuous kinds: per action dimension; () if discrete
    action_high: tuple[float, ...] = ()
    parameters: tuple[PhysicalParameter, ...] = ()
    max_episode_steps: int = 500           # gymnasium's registration (TimeLimit)
    gym_id: str = ""                       # the gymnasium environment whose physics this is
    # the paper's protocol (the authors' code) for this kind: what `rsrl demo --env KIND` runs
    test_lengths: tuple[float, ...] = ()   # m: the perturbed lengths the frozen policy is tested at
    episode_cap: int = 200                 # steps (gymnasium's own v1 limit is 500)
    hidden: int = 16                       # hidden units of the actor
    lr_actor: float = 0.01                 # R-REINFORCE's learning rate (the authors' best lr)

    # --- action space -----------------------------------------------------------------------
    @property
    def continuous_actions(self) -> bool:
        return bool(self.action_low)

    @property
    def action_size(self) -> int:
        """Numbers per environment in one action: 1 (an index) if discrete, else the dimension."""
        return len(self.action_low) if self.continuous_actions else 1

    # --- physical parameters ----------------------------------------------------------------
    @property
    def parameter_names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.parameters)

    def nominal_parameters(self) -> dict[str, float]:
        return {p.name: p.nominal for p in self.parameters}

    def parameter(self, name: str) -> PhysicalParameter:
        """The parameter called ``name``; KeyError with the known names if there is none."""
        for p in self.parameters:
            if p.name == name:
                return p
        raise KeyError(f"{self.kind} has no physical parameter {name!r}; "
                       f"its parameters: {', '.join(self.parameter_names)}")

    def check_parameter(self, name: str, value) -> str | None:
        """None if ``value`` is valid for parameter ``name`` of this kind, else the reason."""
        if name not in self.parameter_names:
            return (f"{self.kind} has no physical parameter {name!r}; "
                    f"its parameters: {', '.join(self.parameter_names)}")
        return self.parameter(name).check(value)

    def check_length(self, value) -> str | None:
        """None if value is a pole length this kind accepts, else the reason (one phrase)."""
        if self.length_range is None:
            return (f"{self.kind} has no pole length to sweep; its physical parameters: "
                    f"{', '.join(self.parameter_names)}")
        low, high = self.length_range
        if isinstance(value, bool) or not isinstance(value, int | float):
            return f"pole length must be a number in metres, got {type(value).__name__} {value!r}"
        if math.isnan(value):
            return "pole length must be a number in metres, got NaN"
        if math.isinf(value):
            return f"pole length must be finite, got {value}"
        if not low <= value <= high:
            return f"pole length {value} m is outside the valid {self.kind} range [{low}, {high}] m"
        return None


def _gravity(nominal: float) -> PhysicalParameter:
    # 0 (free fall, no restoring torque) is a legitimate perturbation; 30 m/s^2 is about 3 g.
    return PhysicalParameter("gravity", "m/s^2", nominal, (0.0, 30.0),
                             "gravitational acceleration (magnitude, pointing down)")


def _mass(name: str, nominal: float, valid_range: tuple[float, float], what: str) -> PhysicalParameter:
    # Ranges: about a decade either side of nominal, rounded inwards. The body keeps its shape:
    # its inertia tensor scales with the mass (a denser body), so the dynamics stay consistent.
    return PhysicalParameter(name, "kg", nominal, valid_range,
                             f"mass of {what}; its inertia tensor scales with it")


# CartPole: gymnasium CartPole-v1 (classic_control/cartpole.py).
# Bounds: one decade either side of nominal; see rsrl_env_node.cartpole for the length's.
_CARTPOLE_PARAMETERS = (
    PhysicalParameter("pole_length", "m", 0.5, (0.05, 5.0),
                      "HALF the pole's length (`length`, pivot to centre of mass); with the "
                      "'consistent' convention polemass_length follows it"),
    PhysicalParameter("masspole", "kg", 0.1, (0.01, 1.0), "mass of the pole"),
    PhysicalParameter("masscart", "kg", 1.0, (0.1, 10.0), "mass of the cart"),
    PhysicalParameter("force_mag", "N", 10.0, (1.0, 100.0),
                      "magnitude of the push on the cart (left for action 0, right for action 1)"),
    PhysicalParameter("gravity", "m/s^2", 9.8, (0.0, 20.0),
                      "gravitational acceleration; at most ~2 g so that the explicit Euler step "
                      "still follows the fall of the shortest pole"),
)

# Acrobot: gymnasium Acrobot-v1 (classic_control/acrobot.py). Each link is a uniform rod: its
# centre of mass sits at half its length and its moment of inertia scales with m l^2 (gymnasium's
# nominal LINK_MOI = 1 kg m^2 at 1 kg, 1 m), except pole_length under the 'paper' convention.
_ACROBOT_PARAMETERS = (
    PhysicalParameter("pole_length", "m", 1.0, (0.2, 3.0),
                      "length of link 1 (LINK_LENGTH_1; the paper's perturbed quantity)"),
    PhysicalParameter("link_length_2", "m", 1.0, (0.2, 3.0),
                      "length of link 2 (moves its centre of mass and scales its inertia)"),
    PhysicalParameter("link_mass_1", "kg", 1.0, (0.1, 10.0), "mass of link 1"),
    PhysicalParameter("link_mass_2", "kg", 1.0, (0.1, 10.0), "mass of link 2"),
)

# Pendulum: gymnasium Pendulum-v1 (classic_control/pendulum.py): a rod of mass m and length l,
# theta'' = 3 g / (2 l) sin(theta) + 3 / (m l^2) u.
_PENDULUM_PARAMETERS = (
    PhysicalParameter("m", "kg", 1.0, (0.1, 10.0), "mass of the pendulum rod"),
    PhysicalParameter("l", "m", 1.0, (0.2, 5.0),
                      "length of the pendulum rod (down to 0.2 m the fall rate sqrt(3 g / 2 l) "
                      "times the 0.05 s step stays well under the semi-implicit Euler limit 2)"),
    PhysicalParameter("g", "m/s^2", 10.0, (0.0, 30.0), "gravitational acceleration (gymnasium's `g`)"),
)

# MuJoCo tasks (gymnasium v5 models; nominal masses are the compiled models' body_mass, from geom
# volumes at density 1000 kg/m^3). `damping` sets the viscous damping of every joint the XML's
# default class damps (N s/m on a slider, N m s/rad on a hinge, one value as in the XML).
_INVERTED_PENDULUM_PARAMETERS = (
    _mass("pole_mass", 5.018591641363306, (0.5, 50.0), "the pole (body 'pole')"),
    _mass("cart_mass", 10.47197551196598, (1.0, 100.0), "the cart (body 'cart')"),
    _gravity(9.81),
    PhysicalParameter("damping", "N s/m; N m s/rad", 1.0, (0.0, 10.0),
                      "viscous damping of the slider (N s/m) and the hinge (N m s/rad)"),
    PhysicalParameter("friction", "N", 0.0, (0.0, 100.0),
                      "dry (Coulomb) friction of the cart on its rail: MuJoCo frictionloss of the "
                      "slider (the model has no contacts, so geom friction would do nothing); the "
                      "motor pushes with at most 300 N"),
)
_INVERTED_DOUBLE_PENDULUM_PARAMETERS = (
    _mass("pole_mass", 4.1987385815227585, (0.4, 40.0), "the lower pole (body 'pole')"),
    _mass("pole2_mass", 4.1987385815227585, (0.4, 40.0), "the upper pole (body 'pole2')"),
    _mass("cart_mass", 10.47197551196598, (1.0, 100.0), "the cart (body 'cart')"),
    _gravity(9.81),
    PhysicalParameter("damping", "N s/m; N m s/rad", 0.05, (0.0, 1.0),
                      "viscous damping of the slider (N s/m) and both hinges (N m s/rad)"),
)
_HOPPER_PARAMETERS = (
    _mass("torso_mass", 3.6651914291880923, (0.4, 36.0), "the torso (body 'torso')"),
    _mass("thigh_mass", 4.057890510886818, (0.4, 40.0), "the thigh (body 'thigh')"),
    _mass("leg_mass", 2.7813566959781637, (0.3, 27.0), "the leg (body 'leg')"),
    _mass("foot_mass", 5.315574769873931, (0.6, 53.0), "the foot (body 'foot')"),
    _gravity(9.81),
    PhysicalParameter("friction", "", 2.0, (0.1, 5.0),
                      "sliding friction coefficient of the foot (geom 'foot_geom'; MuJoCo takes "
                      "the larger of the two geoms' coefficients, the floor's is 1)"),
    PhysicalParameter("damping", "N m s/rad", 1.0, (0.0, 10.0),
                      "viscous damping of the thigh, leg and foot hinges"),
)

ALL_ENV_SPECS: dict[str, EnvSpec] = {
    "CartPole": EnvSpec("CartPole", observation_size=4, num_actions=2, nominal_length=0.5,
                        length_range=(0.05, 5.0), physical_rate_hz=50.0,     # tau 0.02 s
                        joints=("cart", "pole"),                             # push left / right, pole free
                        action_effort=((-10.0, 0.0), (10.0, 0.0)),
                        parameters=_CARTPOLE_PARAMETERS, gym_id="CartPole-v1",
                        test_lengths=(0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8), hidden=16),
    "Acrobot": EnvSpec("Acrobot", observation_size=6, num_actions=3, nominal_length=1.0,
                       length_range=(0.2, 3.0), physical_rate_hz=5.0,        # dt 0.2 s
                       joints=("joint1", "joint2"),                          # elbow torque, shoulder free
                       action_effort=((0.0, -1.0), (0.0, 0.0), (0.0, 1.0)),
                       parameters=_ACROBOT_PARAMETERS, gym_id="Acrobot-v1",
                       test_lengths=(0.7, 0.8, 0.9, 1.0, 1.1, 1.2, 1.3), hidden=64,
                       lr_actor=0.005),   # results/acrobot_reinforce: the lr of its 30-seed sweep
    "Pendulum": EnvSpec("Pendulum", observation_size=3, num_actions=0, nominal_length=1.0,
                        length_range=(0.2, 5.0), physical_rate_hz=20.0,      # dt 0.05 s
                        joints=("hinge",), action_effort=((1.0,),),          # torque u N m
                        action_low=(-2.0,), action_high=(2.0,),
                        parameters=_PENDULUM_PARAMETERS, max_episode_steps=200, gym_id="Pendulum-v1"),
    "InvertedPendulum": EnvSpec(
        "InvertedPendulum", observation_size=4, num_actions=0, nominal_length=None, length_range=None,
        physical_rate_hz=25.0,                                   # timestep 0.02 s x frame_skip 2
        joints=("slider", "hinge"), action_effort=((100.0, 0.0),),   # motor gear 100 on the slider
        action_low=(-3.0,), action_high=(3.0,), parameters=_INVERTED_PENDULUM_PARAMETERS,
        max_episode_steps=1000, gym_id="InvertedPendulum-v5"),
    "InvertedDoublePendulum": EnvSpec(
        "InvertedDoublePendulum", observation_size=9, num_actions=0, nominal_length=None,
        length_range=None, physical_rate_hz=20.0,                # timestep 0.01 s x frame_skip 5
        joints=("slider", "hinge", "hinge2"), action_effort=((500.0, 0.0, 0.0),),   # gear 500
        action_low=(-1.0,), action_high=(1.0,), parameters=_INVERTED_DOUBLE_PENDULUM_PARAMETERS,
        max_episode_steps=1000, gym_id="InvertedDoublePendulum-v5"),
    "Hopper": EnvSpec(
        "Hopper", observation_size=11, num_actions=0, nominal_length=None, length_range=None,
        physical_rate_hz=125.0,                                  # timestep 0.002 s x frame_skip 4
        joints=("rootx", "rootz", "rooty", "thigh_joint", "leg_joint", "foot_joint"),
        action_effort=((0.0, 0.0, 0.0, 200.0, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0, 200.0, 0.0),
                       (0.0, 0.0, 0.0, 0.0, 0.0, 200.0)),          # gear 200 on each hinge motor
        action_low=(-1.0, -1.0, -1.0), action_high=(1.0, 1.0, 1.0), parameters=_HOPPER_PARAMETERS,
        max_episode_steps=1000, gym_id="Hopper-v5"),
}
ALL_ENV_KINDS = tuple(ALL_ENV_SPECS)
MUJOCO_KINDS = ("InvertedPendulum", "InvertedDoublePendulum", "Hopper")

# The kinds the agent node, the evaluator's sweep and the command line offer today (the env node
# and rsrl_gym host every kind of ALL_ENV_SPECS).
ENV_SPECS: dict[str, EnvSpec] = {kind: ALL_ENV_SPECS[kind] for kind in ("CartPole", "Acrobot")}
ENV_KINDS = tuple(ENV_SPECS)


def env_spec(kind: str) -> EnvSpec:
    if kind not in ALL_ENV_SPECS:
        raise ValueError(f"unknown environment kind {kind!r}; expected one of {list(ALL_ENV_KINDS)}")
    return ALL_ENV_SPECS[kind]
