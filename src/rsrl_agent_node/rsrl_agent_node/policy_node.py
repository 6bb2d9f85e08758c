"""policy_node: any policy (Stable-Baselines3, TorchScript, a Python function) acting over topics.

    ros2 run rsrl_agent_node policy_node --ros-args -p policy:=sb3:PPO:/path/model.zip
    ros2 run rsrl_agent_node policy_node --ros-args -p policy:=torchscript:/path/model.pt -p deterministic:=false
    ros2 run rsrl_agent_node policy_node --ros-args -p policy:=python:my_module:act

A frozen policy in the agent's place (node name `rsrl_agent`, the same topics): it answers every
`env/step` (rsrl_msgs/EnvStep) with `agent/action` and publishes `agent/episode`
(rsrl_msgs/EpisodeSummary, mode "eval", algorithm = the policy's label, beta 0) after every
episode it saw from step 0, so the evaluator's sweeps, reports and bags, `rsrl replay` and
`rsrl watch` work for it as for the rsrl agent. The step protocol (resends, restarts, any number
of environments in one message) is the rsrl agent's eval mode (protocol.OnlineAgent); the
policies and the per-episode sampling stream are in external_policy.py.
"""
from __future__ import annotations

import numpy as np
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.parameter import Parameter

from rsrl_agent_node.episode_stats import EpisodeParameters
from rsrl_common.cdr import CdrError, MessageCodec, time_fields
from rsrl_common.env_spec import ENV_SPECS
from rsrl_common.parameters import accept_integers_for_doubles, check_choice, declare, describe, validate_changes
from rsrl_common.spin import run
from rsrl_common.topics import ACTION, ENV_STEP, EPISODE_SUMMARY, STREAM_PUBLISH_QOS, STREAM_QOS
from rsrl_msgs.msg import Action, EnvStep, EpisodeSummary


def make_answerer(frozen, gamma: float):
    """OnlineAgent's eval mode (its EnvSync rules and episode sums) acting with `frozen`."""
    from rsrl_agent_node.env_sync import EnvSyncTable
    from rsrl_agent_node.protocol import OnlineAgent

    class PolicyAnswerer(OnlineAgent):
        def __init__(self):   # no learning agent: only what the eval path uses
            from collections import Counter
            self.gamma, self.frozen, self.mode = float(gamma), frozen, "eval"
            self.continuous, self.no_action = False, np.zeros((), dtype=np.int64)   # discrete kinds
            self.eval_table = EnvSyncTable(gamma)
            self.counts, self.abandoned, self.steps = Counter(), Counter(), 0

        @property
        def training_episodes(self) -> int:
            return 0

    return PolicyAnswerer()


class PolicyNode(Node):
    def __init__(self, **kwargs):
        super().__init__("rsrl_agent", **kwargs)
        import torch
        torch.set_num_threads(1)
        from rsrl_agent_node import external_policy

        self._declare_parameters()
        spec = ENV_SPECS[self.env_kind]
        try:
            self.policy = external_policy.load(self.policy_spec, spec.observation_size, spec.num_actions)
        except external_policy.PolicyError as e:
            raise SystemExit(f"parameter policy: {e}") from None
        self.label = self.get_parameter("label").value or self.policy.label
        deterministic = self.get_parameter("deterministic").value
        self.frozen = external_policy.FrozenExternalPolicy(self.policy, self.get_parameter("seed").value, deterministic)
        self.answerer = make_answerer(self.frozen, self.get_parameter("gamma").value)
        self.malformed = self.other_kind = self.policy_errors = 0
        self.published = {"action entries": 0, "summaries": 0}

        self.step_codec, self.action_codec = MessageCodec(EnvStep), MessageCodec(Action)
        # discrete actions only: Action.action_values (continuous kinds) stays empty
        self.action_fields = {"header.frame_id": "", "action_values": []}
        self.episode_parameters = EpisodeParameters()   # for the summaries (physical parameters of each episode)
        self.action_publisher = self.create_publisher(Action, ACTION, STREAM_PUBLISH_QOS)
        self.summary_publisher = self.create_publisher(EpisodeSummary, EPISODE_SUMMARY, STREAM_PUBLISH_QOS)
        self.summary_msg = EpisodeSummary()
        self.summary_msg.algorithm, self.summary_msg.beta, self.summary_msg.mode = self.label, 0.0, "eval"
        self.create_subscription(EnvStep, ENV_STEP, self.on_env_step, STREAM_QOS, raw=True)
        self.get_logger().info(
            f"policy {self.policy_spec} ({self.label}) on {self.env_kind}, "
            + ("deterministic" if deterministic or not self.policy.samples else
               f"sampled (seed {self.frozen.seed})")
            + f"; listening on '{self.resolve_topic_name(ENV_STEP)}'")

    def _declare_parameters(self):
        fixed = " Fixed while the node runs (read-only)."
        self.policy_spec = declare(self, "policy", "", describe(
            "The policy: sb3:ALGO:/path/model.zip (Stable-Baselines3, e.g. sb3:PPO:/tmp/ppo.zip), "
            "torchscript:/path/model.pt (observations -> action logits) or python:module:function "
            "(observations [n, D] -> probabilities [n, A] or actions [n])." + fixed, read_only=True))
        if not self.policy_spec:
            raise SystemExit("parameter policy: required, e.g. -p policy:=sb3:PPO:/path/model.zip")
        declare(self, "deterministic", True, describe(
            "Act with the most probable action (true) or sample from the policy's action "
            "probabilities with a per-episode stream from (seed, episode) (false). Changeable at runtime."))
        declare(self, "seed", 0, describe(
            "Seed of the sampled mode's per-episode random streams." + fixed, read_only=True,
            int_range=(0, 2**31 - 1)))
        self.env_kind = declare(self, "env", "CartPole", describe(
            "Environment the policy acts in (fixes the observation size and action count); messages "
            "from another kind are dropped." + fixed, read_only=True, choices=tuple(ENV_SPECS)),
            check=check_choice(tuple(ENV_SPECS)))
        declare(self, "gamma", 0.99, describe(
            "Discount factor of EpisodeSummary.discounted_return." + fixed, read_only=True,
            float_range=(1e-6, 1.0)))
        declare(self, "label", "", describe(
            "EpisodeSummary.algorithm of this policy's episodes (empty: from the policy, e.g. sb3_ppo)."
            + fixed, read_only=True))
        accept_integers_for_doubles(self, ["gamma"])
        validate_changes(self, validators={}, on_changed=self.on_parameters_set)

    def on_parameters_set(self, parameters: list[Parameter]):
        for p in parameters:
            if p.name == "deterministic":
                self.frozen.set_greedy(p.value)
                self.get_logger().info("deterministic actions" if p.value else "sampled actions")

    def on_env_step(self, data: bytes):
        from rsrl_agent_node import external_policy, protocol
        try:
            msg = self.step_codec.decode(data)
        except CdrError as e:
            self._malformed(f"does not decode ({e})")
            return
        kind = msg["header.frame_id"]
        if kind and kind != self.env_kind:
            self.other_kind += 1
            if self.other_kind == 1:
                self.get_logger().error(f"the env node runs {kind}, this policy acts in {self.env_kind}: its "
                                        f"messages are dropped (start the policy node with -p env:={kind})")
            return
        try:
            step = protocol.read_step(
                msg["env_id"], msg["episode"], msg["step"], msg["observation_size"], msg["observation"],
                msg["reward"], msg["terminated"], msg["truncated"], msg["pole_length"],
                ENV_SPECS[self.env_kind].observation_size, episode_seed=msg["episode_seed"])
        except protocol.MalformedStep as e:
            self._malformed(f"is malformed ({e})")
            return
        try:
            actions, records = self.answerer.answer_step(step)
        except external_policy.PolicyError as e:
            self.policy_errors += 1
            self.get_logger().error(f"the policy failed on a step, not answered: {e}", throttle_duration_sec=2.0)
            return
        self.episode_parameters.note(step.env_id, step.step, step.pole_length, msg["parameter_names"],
                                     msg["parameter_values"])
        fields = self.action_fields
        fields["header.stamp.sec"], fields["header.stamp.nanosec"] = time_fields(self.get_clock())
        fields["run_id"], fields["env_id"], fields["episode"], fields["step"] = (
            msg["run_id"], msg["env_id"], msg["episode"], msg["step"])
        fields["action"] = actions
        self.action_publisher.publish(self.action_codec.encode(fields))
        self.published["action entries"] += len(actions)
        if records:
            stamp = self.get_clock().now().to_msg()
        for record in records:
            summary = self.summary_msg
            summary.run_id, summary.header.stamp = msg["run_id"], stamp
            summary.env_id, summary.episode = record.env_id, record.episode
            summary.episode_return, summary.discounted_return = record.episode_return, record.discounted_return
            summary.length, summary.terminated, summary.pole_length = record.length, record.terminated, record.pole_length
            summary.parameter_names, summary.parameter_values = self.episode_parameters.of(record.env_id,
                                                                                             record.pole_length)
            summary.training_episodes = 0
            self.summary_publisher.publish(summary)
            self.published["summaries"] += 1

    def _malformed(self, why: str):
        self.malformed += 1
        self.get_logger().error(f"dropped an env step that {why}; malformed so far: {self.malformed}",
                                throttle_duration_sec=2.0)

    def on_shutdown(self):
        for publisher in (self.action_publisher, self.summary_publisher):
            if publisher.get_subscription_count() > 0:
                publisher.wait_for_all_acked(Duration(seconds=1.0))
        self.get_logger().info(
            f"shutting down: {self.answerer.steps} actions chosen; published "
            f"{self.published['action entries']} action entries, {self.published['summaries']} summaries; "
            f"unexpected entries: {dict(self.answerer.counts) or 'none'}; malformed messages: {self.malformed}; "
            f"policy failures: {self.policy_errors}; messages from another environment kind: {self.other_kind}")


def main(args=None):
    raise SystemExit(run(PolicyNode, args))


if __name__ == "__main__":
    main()
