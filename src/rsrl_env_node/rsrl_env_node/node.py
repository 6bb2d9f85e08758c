"""env_node: CartPole, Acrobot, Pendulum or a MuJoCo task over topics (a thin rclpy adapter).

Every kind runs on env_kinds.make_env: CartPole and Acrobot (discrete actions; vector_env's
physics, bit for bit what the node always ran at nominal parameters), Pendulum,
InvertedPendulum, InvertedDoublePendulum and Hopper (continuous actions in Action.action_values).
Every physical parameter of the kind's EnvSpec is a node parameter, applied at each environment's
next reset; EnvStep.parameter_names/values carry the values in force. CartPole/Acrobot's
`pole_length` keeps its own rules (length_convention, pole_length_range randomisation); the
others (CartPole masspole, masscart, force_mag, gravity; Acrobot link_length_2, link_mass_1,
link_mass_2) go the way of Pendulum's and the MuJoCo tasks'.

Publishes `env/step` (rsrl_msgs/EnvStep) after every reset and step, and the state as
sensor_msgs/JointState on `joint_states` (joint_states.py; `publish_joint_states:=false` turns it
off), subscribes to `agent/action` (rsrl_msgs/Action), serves `env/reset` (rsrl_msgs/Reset).
Every episode is seeded from the environment's seed stream and carries its seed
(EnvStep.episode_seed; vector_env's seed_every_episode, docs/reproducibility.md). Steps and actions are
published and taken as their CDR bytes (rsrl_common.cdr), which is faster than rclpy's message
objects; on the wire they are the same messages.

Episode flow (both modes, gymnasium's "next-step" autoreset): a step message whose entry is
terminated or truncated ends that environment's episode; the next step of the node resets it
instead of stepping it, and the following message shows it at step 0 of the next episode (reward 0).
In lockstep mode the agent answers the terminal entry too (its action is ignored): that answer is
what lets the node move on, so the agent always sees every final observation first.

- lockstep: the environments advance only when, for every one of them, the action answering its
  current (episode, step) has arrived. Stale, duplicated, future and invalid actions are dropped,
  counted and logged (rate-limited), never applied (the rules: rsrl_env_node.lockstep). With no answer for `resend_period` seconds the
  current step message is published again, so an agent that starts late, or lost a message,
  picks the loop up.
- realtime: a timer advances the environments at `rate_hz`, holding each environment's last
  valid action like a real plant (0 before the first), so agent latency shows as it would on hardware.
"""
from __future__ import annotations

import time
from collections import Counter

import numpy as np
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

from rsrl_common.cdr import CdrError, MessageCodec, time_fields
from rsrl_common.env_spec import ALL_ENV_KINDS, ALL_ENV_SPECS, ENV_SPECS
from rsrl_common.graph_checks import expect_one_publisher
from rsrl_common.parameters import accept_integers_for_doubles, check_choice, declare, describe, validate_changes
from rsrl_common.run_id import new_run_id, run_id_text
from rsrl_common.spin import run
from rsrl_common.topics import ACTION, ENV_STEP, JOINT_STATES, RESET_SERVICE, STREAM_PUBLISH_QOS, STREAM_QOS
from rsrl_env_node import joint_states, lockstep
from rsrl_env_node.env_kinds import make_env
from rsrl_env_node.vector_env import (
    DEFAULT_MAX_EPISODE_STEPS,
    LENGTH_CONVENTIONS,
    check_pole_length,
    pole_length_range,
)
from rsrl_msgs.msg import Action, EnvStep
from rsrl_msgs.srv import Reset

MODES = ("lockstep", "realtime")
CLASSIC_KINDS = tuple(ENV_SPECS)   # CartPole, Acrobot: vector_env, discrete actions


def parameter_reason(parameter, value):
    """PhysicalParameter.check's reason without its leading name (the callers prefix the name)."""
    reason = parameter.check(value)
    if reason is not None and reason.startswith(parameter.name + " "):
        reason = reason[len(parameter.name) + 1:]
    return reason


class EnvNode(Node):
    def __init__(self, **kwargs):
        super().__init__("rsrl_env", **kwargs)
        self._declare_parameters()
        # CartPole/Acrobot: at nominal parameters bit for bit what the node always ran (vector_env)
        classic = {"length_convention": self.get_parameter("length_convention").value,
                   "length_range": self._length_range(self.get_parameter("pole_length_range").value)
                   } if self.classic else {}
        self.env = make_env(
            self.kind, num_envs=self.num_envs, max_episode_steps=self.max_episode_steps, seed=self.seed,
            parameters={name: self.get_parameter(name).value for name in self.spec.parameter_names},
            seed_every_episode=True, **classic)
        n = self.num_envs
        self.action_size = self.spec.action_size
        # Episode counters restart at 0 with every start of the node: the run id tells runs apart.
        self.run_id = new_run_id()
        self.run_started = self.get_clock().now().to_msg()
        self.episode = np.zeros(n, dtype=np.int64)
        # gymnasium's dtype: float32 for the classic kinds, float64 for MuJoCo
        self.observation = np.zeros((n, self.env.observation_size),
                                    dtype=np.float32 if self.classic or self.kind == "Pendulum" else np.float64)
        self.reward = np.zeros(n)
        self.terminated = np.zeros(n, dtype=bool)
        self.truncated = np.zeros(n, dtype=bool)
        # realtime: held; lockstep: received. Continuous kinds: float32 [n, action size]
        self.action = (np.zeros(n, dtype=np.int64) if self.classic
                       else np.zeros((n, self.action_size), dtype=np.float32))
        self._no_indices = np.zeros(n, dtype=np.int64)   # continuous: the lockstep rules' action indices
        self.answered = np.zeros(n, dtype=bool)       # lockstep: valid action in for this step
        self.dropped = Counter()                      # reason -> count of dropped action entries
        self.steps_taken = 0
        self.last_publish = time.monotonic()

        # Step messages go out and actions come in as CDR bytes (rsrl_common.cdr: rclpy's conversion
        # of every message to and from a Python object was most of a round trip). The fields that
        # never change (kind, env ids, observation size, run) are set once.
        self.step_codec, self.action_codec = MessageCodec(EnvStep), MessageCodec(Action)
        self.step_fields = {"header.frame_id": self.kind, "env_id": np.arange(n),
                            "observation_size": self.env.observation_size, "run_id": self.run_id,
                            "run_started.sec": self.run_started.sec, "run_started.nanosec": self.run_started.nanosec,
                            "parameter_names": list(self.spec.parameter_names)}
        self.step_publisher = self.create_publisher(EnvStep, ENV_STEP, STREAM_PUBLISH_QOS)
        expect_one_publisher(self, ENV_STEP)  # a second env node in this namespace: say so
        self.create_subscription(Action, ACTION, self.on_action, STREAM_QOS, raw=True)
        self.create_service(Reset, RESET_SERVICE, self.on_reset_request)
        self.joint_publisher = None
        if self.get_parameter("publish_joint_states").value:   # also as CDR bytes (cdr.py)
            self.joint_codec = MessageCodec(JointState)
            self.joint_fields = {"header.frame_id": self.kind, "name": joint_states.joint_names(self.kind, n)}
            self.joint_publisher = self.create_publisher(JointState, JOINT_STATES, STREAM_PUBLISH_QOS)

        self.observation[:] = self.env.reset()
        self._note_parameters()
        self.publish_step(new_state=True)
        self.timer = None
        self._start_timer()
        # CartPole/Acrobot: the line they always logged, plus the parameters away from nominal
        shown = [p for p in self.physical_parameters
                 if not self.classic or self.get_parameter(p.name).value != p.nominal]
        physics = ", ".join(
            ([f"pole_length {self.env.pole_length[0]:g} m ({self.get_parameter('length_convention').value})"]
             if self.classic else [])
            + [f"{p.name} {self.get_parameter(p.name).value:g}" + (f" {p.unit}" if p.unit else "") for p in shown])
        self.get_logger().info(
            f"{self.kind} x{n}, {self.mode}, {physics}, max_episode_steps "
            f"{self.max_episode_steps}, seed {self.seed}; run id {run_id_text(self.run_id)}; "
            f"publishing '{self.step_publisher.topic_name}'")

    # --- parameters ---------------------------------------------------------------------------
    def _declare_parameters(self):
        self.kind = declare(self, "env", "CartPole", describe(
            "Which environment to simulate: CartPole, Acrobot (gymnasium CartPole-v1 / Acrobot-v1 "
            "physics, discrete actions), Pendulum (Pendulum-v1), InvertedPendulum, "
            "InvertedDoublePendulum, Hopper (gymnasium's MuJoCo v5 tasks); continuous actions for "
            "the last four (Action.action_values).",
            read_only=True, choices=ALL_ENV_KINDS), check=check_choice(ALL_ENV_KINDS))
        self.spec = spec = ALL_ENV_SPECS[self.kind]
        self.classic = self.kind in CLASSIC_KINDS
        # Every physical parameter of the spec, the one way; CartPole/Acrobot's pole_length has its own
        self.physical_parameters = tuple(p for p in spec.parameters
                                         if not (self.classic and p.name == "pole_length"))
        doubles = ["rate_hz", "resend_period", *spec.parameter_names]
        if self.classic:
            self._declare_pole_length(spec)
        self._declare_physical_parameters(self.physical_parameters)
        self._declare_common_parameters(spec)
        accept_integers_for_doubles(self, doubles, double_array_names=["pole_length_range"] if self.classic else [])
        validators = {p.name: (lambda v, p=p: parameter_reason(p, v)) for p in self.physical_parameters}
        if self.classic:
            validators.update({"pole_length": self._check_pole_length_change,
                               "pole_length_range": self._check_length_range})   # rate_hz, resend_period: their ranges
        validate_changes(self, validators=validators, on_changed=self.on_parameters_set)

    def _declare_physical_parameters(self, parameters):
        """One double parameter per physical parameter of the spec (all of them but CartPole's and
        Acrobot's pole_length, declared by _declare_pole_length)."""
        for p in parameters:
            declare(self, p.name, float(p.nominal), describe(
                p.summary() + " Changeable at any time; the values in force are stamped on every step "
                "message (EnvStep.parameter_names / parameter_values).",
                float_range=p.valid_range, constraints=f"unit: {p.unit or 'dimensionless'}; an integer "
                "value is taken as that number"), check=lambda v, p=p: parameter_reason(p, v))

    def _declare_pole_length(self, spec):
        """CartPole, Acrobot: pole_length, length_convention, pole_length_range (as always)."""
        low, high = pole_length_range(self.kind)
        declare(self, "pole_length", spec.nominal_length, describe(
            "Pole length in metres (CartPole: half-length `length`, nominal 0.5; Acrobot: "
            "LINK_LENGTH_1, nominal 1.0). Changeable at any time; applied at the start of each "
            "environment's next episode; the value in force is stamped on every step message.",
            float_range=(low, high), constraints="an integer value is taken as that number of metres; "
            "refused while pole_length_range is active"), check=lambda v: check_pole_length(self.kind, v))
        declare(self, "length_convention", "consistent", describe(
            "How a pole length change enters the physics: 'consistent' keeps it physically "
            "consistent (CartPole's polemass_length follows); 'paper' reproduces the authors' code "
            "(only CartPole's `length` / Acrobot's LINK_LENGTH_1 change).",
            read_only=True, choices=LENGTH_CONVENTIONS), check=check_choice(LENGTH_CONVENTIONS))
        declare(self, "pole_length_range", [0.0, 0.0], describe(
            "Domain randomisation: [low, high] in metres to draw each episode's pole length "
            "uniformly from (overrides pole_length); [0, 0] turns it off. Applied at the next reset.",
            constraints=f"low <= high within [{low}, {high}] m, or [0, 0]; integers are taken as metres"),
            check=self._check_length_range)

    def _declare_common_parameters(self, spec):
        self.seed = declare(self, "seed", 0, describe(
            "Seed of the environments' episode seed streams (environment i's stream is seed + i; "
            "each episode's initial state is gymnasium's reset(seed=EnvStep.episode_seed)).",
            read_only=True, int_range=(0, 2**31 - 1)))
        default_steps = DEFAULT_MAX_EPISODE_STEPS if self.classic else spec.max_episode_steps
        self.max_episode_steps = declare(self, "max_episode_steps", default_steps, describe(
            "Steps after which an episode is truncated. Default: gymnasium's registration (CartPole "
            "and Acrobot 500, Pendulum 200, the MuJoCo tasks 1000; a node started alone behaves like "
            "gymnasium's env); rsrl launch, rsrl demo and train.launch.py set 200, the paper's "
            "protocol.", read_only=True, int_range=(1, 1_000_000)))
        self.num_envs = declare(self, "num_envs", 1, describe(
            "Number of environments stepped together and published in one message.",
            read_only=True, int_range=(1, 4096)))
        self.mode = declare(self, "mode", "lockstep", describe(
            "'lockstep': advance when the answering actions arrive; 'realtime': advance at rate_hz "
            "holding the last action.", read_only=True, choices=MODES), check=check_choice(MODES))
        declare(self, "rate_hz", spec.physical_rate_hz, describe(
            "realtime mode: steps per second (default: the physics' own rate, CartPole 50, Acrobot 5, "
            "Pendulum 20, InvertedPendulum 25, InvertedDoublePendulum 20, Hopper 125).",
            float_range=(0.1, 10_000.0)))
        declare(self, "publish_joint_states", True, describe(
            "Publish the state as sensor_msgs/JointState on 'joint_states' after every reset and "
            "step (joint names, units: rsrl_env_node/joint_states.py); false: EnvStep only.",
            read_only=True))
        declare(self, "resend_period", 1.0, describe(
            "lockstep mode: seconds without an answer after which the current step message is "
            "published again.", float_range=(0.05, 60.0)))

    def _check_pole_length_change(self, value):
        randomised = self._length_range(self.get_parameter("pole_length_range").value)
        if randomised is not None:
            return (f"would be ignored: pole_length_range {list(randomised)} m draws each episode's "
                    "length; set pole_length_range to [0.0, 0.0] first")
        return check_pole_length(self.kind, value)

    def _check_length_range(self, value):
        try:
            values = [float(v) for v in value]
        except (TypeError, ValueError):
            return f"must be [low, high] in metres, got {value!r}"
        if len(values) != 2:
            return f"must be two numbers [low, high] in metres, got {len(values)}"
        if values == [0.0, 0.0]:
            return None
        for v in values:
            reason = check_pole_length(self.kind, v)
            if reason is not None:
                return reason
        if values[0] > values[1]:
            return f"low {values[0]} m is above high {values[1]} m"
        return None

    @staticmethod
    def _length_range(value):
        values = [float(v) for v in value]
        return None if values == [0.0, 0.0] else tuple(values)

    def on_parameters_set(self, parameters: list[Parameter]):
        for p in parameters:
            if p.name == "pole_length":
                self.env.set_pole_length(float(p.value))
                self.get_logger().info(f"pole_length {float(p.value):g} m from the next episode on")
            elif p.name == "pole_length_range":
                self.env.set_length_randomization(self._length_range(p.value))
                self.get_logger().info(f"pole_length_range {list(p.value)} from the next episode on")
            elif p.name in ("rate_hz", "resend_period"):
                self._start_timer()
            elif p.name in self.spec.parameter_names:   # every other physical parameter
                self.env.set_parameter(p.name, float(p.value))
                unit = self.spec.parameter(p.name).unit
                self.get_logger().info(f"{p.name} {float(p.value):g}{' ' + unit if unit else ''} "
                                       "from each environment's next episode on")

    def _start_timer(self):
        if self.timer is not None:
            self.destroy_timer(self.timer)
        if self.mode == "realtime":
            self.timer = self.create_timer(1.0 / self.get_parameter("rate_hz").value, self.advance)
        else:  # checks 4x per period, so an unanswered step waits between 1 and 1.25 periods
            self.timer = self.create_timer(self.get_parameter("resend_period").value / 4, self.resend)

    # --- stepping -----------------------------------------------------------------------------
    def advance(self):
        """One step of every environment; those whose episode ended last step are reset instead."""
        ending = self.terminated | self.truncated
        if not ending.all():
            obs, reward, terminated, truncated = self.env.step(self.action)
            self.observation[:], self.reward[:] = obs, reward
            self.terminated[:], self.truncated[:] = terminated, truncated
        if ending.any():
            self.observation[:] = self.env.reset(mask=ending)
            self._note_parameters()
            self.episode[ending] += 1
            self.reward[ending] = 0.0
            self.terminated[ending] = self.truncated[ending] = False
        self.steps_taken += 1
        self.answered[:] = False
        self.publish_step(new_state=True)

    def publish_step(self, new_state: bool = False):
        """Publish the current step (again, for a resend); with new_state also its JointState."""
        fields = self.step_fields
        fields["header.stamp.sec"], fields["header.stamp.nanosec"] = stamp = time_fields(self.get_clock())
        fields["episode"], fields["step"] = self.episode, self.env.episode_steps
        fields["observation"], fields["reward"] = self.observation.reshape(-1), self.reward
        fields["terminated"], fields["truncated"] = self.terminated, self.truncated
        fields["episode_seed"] = self.env.episode_seed
        fields["pole_length"], fields["parameter_values"] = self.pole_length, self.parameter_values
        self.step_publisher.publish(self.step_codec.encode(fields))
        self.last_publish = time.monotonic()
        if new_state and self.joint_publisher is not None:
            self.publish_joint_states(stamp)

    def _note_parameters(self):
        """After a reset: the pole length and physical parameters in force, for the step messages."""
        values = self.env.parameter_values()
        table = np.stack([values[name] for name in self.spec.parameter_names], axis=1)   # [n, P]
        self.parameter_values = table.reshape(-1)
        length = "pole_length" if self.classic else "l" if self.kind == "Pendulum" else None
        self.pole_length = values[length] if length else np.full(self.num_envs, np.nan)

    def publish_joint_states(self, stamp):
        fields = self.joint_fields
        fields["header.stamp.sec"], fields["header.stamp.nanosec"] = stamp
        at_start = self.env.episode_steps == 0
        if self.classic:
            arrays = joint_states.joint_arrays(self.kind, self.env.state, self.action, at_start)
        else:
            position, velocity = self.env.joint_state()
            arrays = joint_states.continuous_joint_arrays(self.kind, position, velocity, self.action, at_start)
        fields["position"], fields["velocity"], fields["effort"] = arrays
        self.joint_publisher.publish(self.joint_codec.encode(fields))

    def resend(self):
        """lockstep: publish the current step again if it has gone unanswered for resend_period."""
        waited = time.monotonic() - self.last_publish
        if not self.answered.all() and waited >= self.get_parameter("resend_period").value:
            self.publish_step()

    def on_action(self, data: bytes):
        """An Action message, as the CDR bytes DDS delivered (rsrl_common.cdr)."""
        try:
            msg = self.action_codec.decode(data)
        except CdrError as e:
            self._drop("malformed", 1, str(e))
            return
        env_id, episode, step = (msg[name].astype(np.int64) for name in ("env_id", "episode", "step"))
        n = len(env_id)
        if self.classic:
            action = msg["action"].astype(np.int64)
            if not (len(episode) == len(step) == len(action) == n):
                self._drop("malformed", n or 1, "arrays of different lengths "
                           f"(env_id {n}, episode {len(episode)}, step {len(step)}, action {len(action)})")
                return
            num_actions = self.env.num_actions
        else:   # continuous: action_values [n x action size]; the rules see index 0 (valid) or -1 (not finite)
            values = msg["action_values"]
            if not (len(episode) == len(step) == n) or len(values) != n * self.action_size:
                self._drop("malformed", n or 1, f"arrays of different lengths (env_id {n}, episode "
                           f"{len(episode)}, step {len(step)}, action_values {len(values)}; {self.kind} "
                           f"takes {self.action_size} per entry)")
                return
            values = values.reshape(n, self.action_size)
            finite = np.isfinite(values).all(axis=1)
            action = self._no_indices[:n] if n <= self.num_envs and finite.all() else np.where(finite, 0, -1)
            num_actions = 1
        codes = lockstep.classify(
            env_id, episode, step, action, current_episode=self.episode,
            current_step=self.env.episode_steps, answered=self.answered,
            ending=self.terminated | self.truncated, num_actions=num_actions,
            lockstep=self.mode == "lockstep")
        applied = lockstep.last_per_env(env_id, codes == lockstep.ACCEPTED)
        if self.classic:
            self.action[env_id[applied]] = action[applied]
        else:   # a non-finite answer to an ending step lets the env move on but is not held
            held = applied[finite[applied]]
            self.action[env_id[held]] = values[held]
        self.answered[env_id[applied]] = True
        if len(applied) < n:
            for code in np.unique(codes[codes != lockstep.ACCEPTED]):
                dropped = np.flatnonzero(codes == code)
                i = dropped[0]
                shown = action[i] if self.classic else values[i].tolist()
                self._drop(lockstep.REASONS[code - 1], len(dropped),
                           f"env {env_id[i]} episode {episode[i]} step {step[i]} action {shown}")
        if self.mode == "lockstep" and self.answered.all():
            self.advance()

    def _drop(self, reason, count, detail):
        self.dropped[reason] += count
        self.get_logger().warning(
            f"dropped action ({reason}: {detail}); dropped so far: {dict(self.dropped)}",
            throttle_duration_sec=2.0)

    def on_reset_request(self, request: Reset.Request, response: Reset.Response):
        if request.use_seed and not 0 <= request.seed < 2**31:
            response.success = False
            response.message = f"seed must be in [0, 2^31), got {request.seed}"
            return response
        self.observation[:] = self.env.reset(seed=request.seed if request.use_seed else None)
        self._note_parameters()
        self.episode += 1
        self.reward[:] = 0.0
        self.terminated[:] = self.truncated[:] = False
        self.answered[:] = False
        self.publish_step(new_state=True)
        response.success = True
        response.episode = int(self.episode[0])
        response.episodes = self.episode.astype(np.uint32).tolist()
        response.run_id = self.run_id
        response.message = f"reset {self.num_envs} environment(s)" + (
            f" with seed {request.seed}" if request.use_seed else "")
        self.get_logger().info(response.message)
        return response

    def on_shutdown(self):
        # finished = ended in a published step; the last one may not have been reset yet (an agent
        # that stops at max_episodes does not answer its final step), so count the ending ones too
        finished = int(self.episode.sum() + (self.terminated | self.truncated).sum())
        self.get_logger().info(
            f"shutting down after {self.steps_taken} steps, {finished} finished "
            f"episodes; dropped actions: {dict(self.dropped) or 'none'}")


def main(args=None):
    raise SystemExit(run(EnvNode, args))


if __name__ == "__main__":
    main()
