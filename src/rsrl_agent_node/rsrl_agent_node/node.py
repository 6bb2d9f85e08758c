"""agent_node: online R-REINFORCE / R-AC (and REINFORCE + baseline) over topics.

A thin rclpy adapter around the algorithm core (rsrl_agent_node.algorithms, K = 1) and the step
protocol core (protocol.OnlineAgent; read its docstring for the per-entry rules). Subscribes
`env/step` (rsrl_msgs/EnvStep), publishes `agent/action` (rsrl_msgs/Action) for every message
and `agent/episode` (rsrl_msgs/EpisodeSummary) after every finished episode; in training,
`agent/metrics` (rsrl_msgs/AgentMetrics: losses, |TD error|, entropy, gradient norms, weight range,
step sizes of one update) after every metrics_every-th update. Steps and actions
are taken and published as their CDR bytes (rsrl_common.cdr), which is faster than rclpy's
message objects; on the wire they are the same messages.

- mode 'train': learns online (R-AC every step, R-REINFORCE at each episode end); needs
  num_envs = 1 on the env node (a message with more environments is refused and dropped).
  mode 'eval': frozen policy (sampled, or argmax with greedy:=true), for any number of envs.
  `mode` can change at runtime; the partial episode is abandoned at a switch.
- Checkpoints (checkpoint_dir non-empty): written atomically every checkpoint_every training
  episodes, after max_episodes and at a clean shutdown; a restart with the same checkpoint_dir
  resumes from the newest one (refused if its hyperparameters differ from the parameters).
- tensorboard_dir non-empty: TensorBoard curves of the training, one point per training episode
  (its return and the metrics of its updates, training_metrics.py) in
  <tensorboard_dir>/<env>/<algorithm>_beta<beta>_lr<lr_actor>_seed<seed>.
- max_episodes > 0: after that many training episodes (counted across restarts) the agent saves
  and then, with after_training 'exit' (default), exits with code 0 so a launched training run
  finishes; with 'eval' it switches to eval mode and keeps answering.
Training hyperparameters (algorithm, beta, gamma, lr_actor, lr_critic, weight_form, hidden,
critic_hidden, seed, env), checkpoint, checkpoint_dir and max_episodes are read_only: fixed while the node runs.
Messages from another environment kind are dropped and reported once (not once per resend).
Continuous kinds (Pendulum and the MuJoCo tasks): a Gaussian policy (algorithms/distributions.py),
its actions, clipped to the kind's bounds, in Action.action_values.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
from rclpy.duration import Duration
from rclpy.logging import LoggingSeverity
from rclpy.node import Node
from rclpy.parameter import Parameter

from rsrl_common.cdr import CdrError, MessageCodec, time_fields
from rsrl_common.env_spec import ALL_ENV_SPECS
from rsrl_common.graph_checks import expect_one_publisher
from rsrl_common.parameters import accept_integers_for_doubles, check_choice, declare, describe, validate_changes
from rsrl_common.spin import request_exit, run
from rsrl_common.topics import ACTION, AGENT_METRICS, ENV_STEP, EPISODE_SUMMARY, STREAM_PUBLISH_QOS, STREAM_QOS
from rsrl_msgs.msg import Action, AgentMetrics, EnvStep, EpisodeSummary

MODES = ("train", "eval")
AFTER_TRAINING = ("exit", "eval")
# every kind the env node hosts: discrete (CartPole, Acrobot) and continuous (EnvSpec.action_low/high)
ENV_KINDS = tuple(ALL_ENV_SPECS)
HYPERPARAMETERS = ("algorithm", "beta", "gamma", "lr_actor", "lr_critic", "weight_form", "hidden", "critic_hidden",
                   "seed", "env")
CHECKPOINT_PREFIX = "agent_"
METRICS_EVERY = 10   # agent/metrics every this many updates by default (bench/bench_metrics.py)


class AgentNode(Node):
    def __init__(self, **kwargs):
        super().__init__("rsrl_agent", **kwargs)
        import torch  # heavy: imported when the node starts, not when the module is read
        torch.set_num_threads(1)
        from rsrl_agent_node import algorithms, protocol
        from rsrl_agent_node.episode_stats import EpisodeParameters, Progress

        self.algorithms, self.protocol = algorithms, protocol
        self._declare_parameters()
        self.agents, origin = self._make_or_resume_agents()
        self.online = protocol.OnlineAgent(self.agents, self.gamma, mode=self.get_parameter("mode").value,
                                           greedy=self.get_parameter("greedy").value)
        self.progress = Progress(window=20)
        self.malformed = 0
        self.other_kind = 0           # messages from an environment of another kind (dropped)
        self.refused_vectorised = 0
        self.published = {"action entries": 0, "summaries": 0, "metrics": 0}   # what a recording must hold
        self.saved_at = None          # training_episodes of the last checkpoint written
        self.finished = False         # max_episodes reached

        # Steps come in and actions go out as CDR bytes (rsrl_common.cdr: rclpy's conversion of
        # every message to and from a Python object was most of a round trip).
        self.step_codec, self.action_codec = MessageCodec(EnvStep), MessageCodec(Action)
        # discrete kinds fill Action.action, continuous ones Action.action_values (the other stays empty)
        self.continuous = self.agents.continuous
        self.action_fields = {"header.frame_id": "", ("action" if self.continuous else "action_values"): []}
        self.episode_parameters = EpisodeParameters()   # for the summaries
        self.action_publisher = self.create_publisher(Action, ACTION, STREAM_PUBLISH_QOS)
        self.summary_publisher = self.create_publisher(EpisodeSummary, EPISODE_SUMMARY, STREAM_PUBLISH_QOS)
        self.summary_msg = EpisodeSummary()
        self.summary_msg.algorithm, self.summary_msg.beta = self.algorithm, self.beta
        self.metrics_publisher = self.create_publisher(AgentMetrics, AGENT_METRICS, STREAM_PUBLISH_QOS)
        self.metrics_codec = MessageCodec(AgentMetrics)   # published as CDR bytes too: cheaper than a message
        self.metrics_fields = {"header.frame_id": "", "algorithm": self.algorithm, "beta": self.beta, "seed": self.seed}
        self.metrics_every = self.get_parameter("metrics_every").value
        self.updates_seen = int(self.agents.updates[0])   # agents.updates at the last step
        self.curves, self.tensorboard = self._open_tensorboard()
        self.create_subscription(EnvStep, ENV_STEP, self.on_env_step, STREAM_QOS, raw=True)
        expect_one_publisher(self, ENV_STEP, reader="the agent")  # two env nodes: say so (issue 32)
        self.get_logger().info(
            f"{self.algorithm} beta {self.beta:g} gamma {self.gamma:g} lr_actor {self.lr_actor:g} "
            f"lr_critic {self.lr_critic:g} hidden {self.hidden}"
            + (f" critic_hidden {self.critic_hidden}" if self.critic_hidden else "") + f" seed {self.seed} on {self.env_kind}, "
            f"mode {self.online.mode}; {origin}; training episodes so far "
            f"{self.online.training_episodes}; listening on '{self.resolve_topic_name(ENV_STEP)}'")

    # --- parameters ---------------------------------------------------------------------------
    def _declare_parameters(self):
        from rsrl_agent_node.algorithms import ALGORITHMS
        # Read-only: the network, its Adam state and its checkpoints belong to these values; to
        # train with others, restart the node with -p NAME:=VALUE (and a new checkpoint_dir).
        fixed = " Fixed while the node runs (read-only)."

        def known_algorithm(value):
            try:
                self.algorithms.canonical_algorithm(value)
            except ValueError:
                return f"must be one of {list(ALGORITHMS)}, got {value!r}"
            return None

        self.algorithm = self.algorithms.canonical_algorithm(declare(self, "algorithm", "r_reinforce", describe(
            "Learning algorithm: 'r_reinforce' (Alg. 1; beta = 0 is REINFORCE), 'reinforce_baseline' "
            "(risk-neutral REINFORCE with a learned baseline, beta must be 0) or 'r_ac' (Alg. 2, online "
            "risk-sensitive actor-critic)." + fixed, read_only=True, choices=ALGORITHMS),
            check=known_algorithm))
        self.beta = declare(self, "beta", 0.0, describe(
            "Risk parameter of the exponential criterion: 0 risk-neutral, < 0 risk-averse, > 0 "
            "risk-seeking." + fixed, read_only=True, float_range=(-100.0, 100.0)))
        self.gamma = declare(self, "gamma", 0.99, describe(
            "Discount factor (also used for EpisodeSummary.discounted_return)." + fixed,
            read_only=True, float_range=(1e-6, 1.0)))
        # The defaults depend on the algorithm (algorithms/defaults.py; each learns CartPole, see
        # bench/bench_defaults.py): R-AC needs a critic ten times faster than its actor.
        from rsrl_agent_node.algorithms.defaults import defaults_for, describe_defaults
        self.lr_actor = declare(self, "lr_actor", defaults_for(self.algorithm)["lr_actor"], describe(
            "Actor (policy) Adam learning rate alpha. Default per algorithm: "
            + describe_defaults("lr_actor") + "." + fixed, read_only=True, float_range=(0.0, 10.0)))
        self.lr_critic = declare(self, "lr_critic", defaults_for(self.algorithm)["lr_critic"], describe(
            "Critic Adam learning rate alpha_bar (r_ac, reinforce_baseline). Default per algorithm: "
            + describe_defaults("lr_critic") + "." + fixed, read_only=True,
            float_range=(0.0, 10.0)))
        from rsrl_agent_node.algorithms.weights import WEIGHT_FORMS
        self.weight_form = declare(self, "weight_form", "alg1", describe(
            "r_reinforce's weight: 'alg1' = (1/beta) e^{beta R_t}, the paper's Alg. 1 (its constant "
            "1/beta acts as a natural baseline for beta < 0); 'centred' = (e^{beta R_t} - 1)/beta, "
            "continuous at beta = 0 (use it for |beta| << 1/R); 'exact' = (e^{beta R_0} - e^{beta P_t})/beta "
            "and 'exact_whole' = e^{beta R_0}/beta, unbiased for Alg. 1's objective (an ablation; "
            "docs/maths.md)." + fixed, read_only=True,
            choices=WEIGHT_FORMS), check=check_choice(WEIGHT_FORMS))
        self.hidden = declare(self, "hidden", 16, describe(
            "Hidden units of the one-hidden-layer actor/critic networks (paper: 16 CartPole, 64 Acrobot)."
            + fixed, read_only=True, int_range=(1, 4096)))
        self.critic_hidden = declare(self, "critic_hidden", int(defaults_for(self.algorithm)["critic_hidden"]), describe(
            "Hidden units of the critic (r_ac, reinforce_baseline); 0: as wide as the actor (hidden). "
            "Default per algorithm: " + describe_defaults("critic_hidden") + " (a 16-unit R-AC critic "
            "lets 2-4 of 10 CartPole seeds fall back after reaching the cap)." + fixed,
            read_only=True, int_range=(0, 4096)))
        self.seed = declare(self, "seed", 0, describe(
            "Seed of the initial weights and of the action sampling stream." + fixed, read_only=True,
            int_range=(0, 2**31 - 1)))
        self.env_kind = declare(self, "env", "CartPole", describe(
            "Environment the agent acts in; fixes the observation size and the actions: CartPole "
            "4 / 2 actions, Acrobot 6 / 3 (softmax policy); Pendulum, InvertedPendulum, "
            "InvertedDoublePendulum, Hopper: continuous actions (Gaussian policy). Messages from "
            "another kind are dropped." + fixed, read_only=True, choices=ENV_KINDS), check=check_choice(ENV_KINDS))
        declare(self, "mode", "train", describe(
            "'train': learn online (needs num_envs = 1); 'eval': frozen policy for any number of "
            "environments. Changeable at runtime; a switch abandons the partial episode.", choices=MODES),
            check=check_choice(MODES))
        declare(self, "greedy", False, describe(
            "eval mode: act with the most probable action instead of sampling."))
        declare(self, "checkpoint", "", describe(
            "Checkpoint file to start from (its hyperparameters must equal the parameters); empty: "
            "fresh weights. A newer checkpoint in checkpoint_dir takes precedence (resume)." + fixed,
            read_only=True))
        declare(self, "checkpoint_dir", "", describe(
            "Directory for checkpoints (empty: none). A restart with the same directory resumes from "
            "its newest checkpoint." + fixed, read_only=True))
        declare(self, "checkpoint_every", 50, describe(
            "Write a checkpoint every this many training episodes (0: only after max_episodes and at "
            "shutdown).", int_range=(0, 1_000_000)))
        declare(self, "keep_checkpoints", 3, describe(
            "How many of the newest checkpoints to keep in checkpoint_dir (older ones are deleted).",
            int_range=(1, 1_000_000)))
        declare(self, "max_episodes", 0, describe(
            "Training episodes (counted across restarts) after which the agent saves and stops "
            "training, see after_training; 0: no limit." + fixed, read_only=True,
            int_range=(0, 1_000_000_000)))
        declare(self, "after_training", "exit", describe(
            "What to do at max_episodes: 'exit' the node (code 0) or switch to 'eval' mode.",
            choices=AFTER_TRAINING), check=check_choice(AFTER_TRAINING))
        declare(self, "metrics_every", METRICS_EVERY, describe(
            "Publish agent/metrics (rsrl_msgs/AgentMetrics) after every this many updates (R-AC: "
            "steps, REINFORCE family: episodes); 0: never. The default keeps the training loop "
            "within 5 % of its speed without metrics (bench/bench_metrics.py).", int_range=(0, 1_000_000)))
        declare(self, "tensorboard_dir", "", describe(
            "Write TensorBoard curves of the training here (one point per training episode: return, "
            "length and the mean metrics of its updates), in the run <env>/<algorithm>_beta.._lr.._seed..; "
            "empty: none. `tensorboard --logdir DIR` shows them." + fixed, read_only=True))
        declare(self, "log_every", 10, describe(
            "Log progress every this many training episodes (eval episodes: every one is logged at "
            "debug level).", int_range=(1, 1_000_000)))

        accept_integers_for_doubles(self, ["beta", "gamma", "lr_actor", "lr_critic"])
        validate_changes(self, validators={
            "mode": check_choice(MODES), "after_training": check_choice(AFTER_TRAINING),
        }, on_changed=self.on_parameters_set)

    def on_parameters_set(self, parameters: list[Parameter]):
        for p in parameters:
            if p.name == "mode" and p.value != self.online.mode:
                self.online.set_mode(p.value)
                self.get_logger().info(
                    f"mode {p.value}: partial episode abandoned; "
                    + ("learning from the next step 0" if p.value == "train" else "policy frozen"))
            elif p.name == "greedy":
                self.online.frozen.set_greedy(p.value)
            elif p.name == "metrics_every":
                self.metrics_every = p.value

    # --- agents: fresh, from a checkpoint, or resumed -----------------------------------------
    def _make_or_resume_agents(self):
        alg = self.algorithms
        spec = ALL_ENV_SPECS[self.env_kind]
        obs_size, num_actions = spec.observation_size, spec.num_actions
        space = dict(action_low=spec.action_low, action_high=spec.action_high) if spec.num_actions == 0 else {}
        try:
            # the algorithm's own parameters, and any other one set to a non-default value, which
            # make_agents then refuses (a setting that would do nothing)
            uses = alg.parameters_of(self.algorithm)
            from rsrl_agent_node.algorithms.defaults import defaults_for
            defaults = defaults_for(self.algorithm)
            options = {name: value for name, value, default in (
                ("lr_critic", self.lr_critic, defaults["lr_critic"]),
                ("critic_hidden", self.critic_hidden or None, defaults["critic_hidden"] or None),
                ("weight_form", self.weight_form, "alg1")) if name in uses or value != default}
            wanted = alg.make_agents(self.algorithm, obs_size, num_actions, self.hidden, beta=self.beta,
                                     gamma=self.gamma, lr_actor=self.lr_actor, seed=self.seed, **space, **options)
        except ValueError as e:
            raise SystemExit(f"invalid hyperparameters: {e}") from None
        directory = self.get_parameter("checkpoint_dir").value
        start_file = self.get_parameter("checkpoint").value
        path = alg.latest_checkpoint(directory) if directory else None
        origin = f"resumed from {path}" if path is not None else None
        if path is None and start_file:
            path, origin = Path(start_file), f"started from {start_file}"
        if path is None:
            return wanted, "fresh weights" + (f"; checkpoints in {directory}" if directory else "")
        try:
            agents = alg.load(path)
        except alg.CheckpointError as e:
            raise SystemExit(f"cannot load checkpoint: {e}") from None
        have, want = agents.hyperparameters(), wanted.hyperparameters()
        differ = [f"{k}: checkpoint {have.get(k)!r}, parameters {want[k]!r}" for k in want if have.get(k) != want[k]]
        if differ:
            raise SystemExit(f"checkpoint {path} was trained with other hyperparameters ("
                             + "; ".join(differ) + "): pass the checkpoint's values or use another "
                             "checkpoint_dir / checkpoint")
        if bool(agents.pending[0]) or int(agents.t[0]) > 0:
            agents.abandon_episode()   # the env has moved on; never continue a stale partial episode
        agents.train = True
        return agents, origin

    def _open_tensorboard(self):
        """(TrainingCurves, TensorBoardRuns) for tensorboard_dir, or (None, None) without one."""
        directory = self.get_parameter("tensorboard_dir").value
        if not directory:
            return None, None
        from rsrl_agent_node.training_metrics import TensorBoardRuns, TrainingCurves, run_name, sample_for

        name = f"{self.env_kind.lower()}/{run_name(self.algorithm, self.beta, self.lr_actor, self.seed)}"
        done = self.online.training_episodes   # resumed: TensorBoard drops the older points after it
        try:
            runs = TensorBoardRuns(directory, [name], purge_steps=[done + 1] if done else None)
        except OSError as e:
            raise SystemExit(f"cannot write TensorBoard files in tensorboard_dir {directory!r}: {e}") from None
        runs.add_text(0, "hyperparameters", ", ".join(f"{k} {v}" for k, v in self.agents.hyperparameters().items()))
        self.get_logger().info(f"TensorBoard curves in {runs.paths[0]}")
        return TrainingCurves(1, self.algorithms.METRIC_NAMES, updates=self.agents.updates,
                              sample=sample_for(self.agents)), runs

    def save_checkpoint(self, why: str) -> None:
        directory = self.get_parameter("checkpoint_dir").value
        if not directory:
            return
        episodes = self.online.training_episodes
        path = Path(directory) / f"{CHECKPOINT_PREFIX}{episodes:09d}.pt"
        self.algorithms.save(self.agents, path)
        self.saved_at = episodes
        keep = self.get_parameter("keep_checkpoints").value
        old = sorted(Path(directory).glob(f"{CHECKPOINT_PREFIX}*.pt"))[:-keep]
        for stale in old:
            stale.unlink(missing_ok=True)
        self.get_logger().info(f"checkpoint {path} ({why}, {episodes} training episodes)")

    # --- the step loop ------------------------------------------------------------------------
    def on_env_step(self, data: bytes):
        """An EnvStep message, as the CDR bytes DDS delivered (rsrl_common.cdr)."""
        try:
            msg = self.step_codec.decode(data)
        except CdrError as e:
            self.malformed += 1
            self.get_logger().error(f"dropped an env step that does not decode ({e}); malformed so far: "
                                    f"{self.malformed}", throttle_duration_sec=2.0)
            return
        kind = msg["header.frame_id"]
        if kind and kind != self.env_kind:
            self.other_kind += 1
            if self.other_kind == 1:
                self.get_logger().error(
                    f"the env node runs {kind}, this agent acts in {self.env_kind}: "
                    f"its messages are dropped (start the agent with -p env:={kind})")
            return
        try:
            step = self.protocol.read_step(
                msg["env_id"], msg["episode"], msg["step"], msg["observation_size"], msg["observation"],
                msg["reward"], msg["terminated"], msg["truncated"], msg["pole_length"],
                ALL_ENV_SPECS[self.env_kind].observation_size, episode_seed=msg["episode_seed"])
        except self.protocol.MalformedStep as e:
            self.malformed += 1
            self.get_logger().error(f"dropped a malformed env step ({e}); malformed so far: {self.malformed}",
                                    throttle_duration_sec=2.0)
            return
        if self.online.mode == "train" and len(step) > 1:
            self.refused_vectorised += 1
            self.get_logger().error(
                f"training needs num_envs = 1 on the env node, this message has {len(step)} "
                "environments: dropped (start the env with -p num_envs:=1, or set mode:=eval here)",
                throttle_duration_sec=5.0)
            return
        self.episode_parameters.note(step.env_id, step.step, step.pole_length, msg["parameter_names"],
                                     msg["parameter_values"])
        mode = self.online.mode
        actions, records = self.online.answer_step(step)   # eval: every environment at once
        self.publish_actions(msg, actions)
        self.progress.add_steps(len(step))
        if mode == "train":
            self.after_update(msg)
        if records:
            stamp = self.get_clock().now().to_msg()   # the episodes ended in this one message
        for record in records:
            self.publish_summary(record, mode, msg["run_id"], stamp)  # an episode ends in its run's last step
            if mode == "train":
                self.after_training_episode(record)

    def publish_actions(self, step: dict, actions):
        """Answer every entry of `step` (decoded EnvStep fields), in its order (so its
        env/episode/step arrays are the answer's)."""
        fields = self.action_fields
        fields["header.stamp.sec"], fields["header.stamp.nanosec"] = time_fields(self.get_clock())
        fields["run_id"] = step["run_id"]
        fields["env_id"], fields["episode"], fields["step"] = step["env_id"], step["episode"], step["step"]
        if self.continuous:
            fields["action_values"] = np.asarray(actions, dtype=np.float32).reshape(-1)   # [n x d] row-major
        else:
            fields["action"] = actions
        self.action_publisher.publish(self.action_codec.encode(fields))
        self.published["action entries"] += len(actions)

    def after_update(self, step: dict):
        """If the agent learnt from this step (one environment in training: at most one update),
        publish agent/metrics every metrics_every updates and feed the TensorBoard curves."""
        updates = int(self.agents.updates[0])
        if updates == self.updates_seen:
            return
        self.updates_seen = updates
        if self.curves is not None:
            self.curves.after_step(self.agents)
        if self.metrics_every and updates % self.metrics_every == 0:
            self.publish_metrics(step, updates)

    def publish_metrics(self, step: dict, updates: int):
        fields = self.metrics_fields
        fields["header.stamp.sec"], fields["header.stamp.nanosec"] = time_fields(self.get_clock())
        fields["run_id"], fields["env_id"], fields["episode"] = step["run_id"], step["env_id"][0], step["episode"][0]
        fields["training_episodes"], fields["updates"] = self.online.training_episodes, updates
        for name, values in self.agents.metrics.items():
            fields[name] = values[0]
        self.metrics_publisher.publish(self.metrics_codec.encode(fields))
        self.published["metrics"] += 1

    def publish_summary(self, record, mode: str, run_id: int, stamp):
        msg = self.summary_msg   # reused: publish() serialises it before returning
        msg.run_id = run_id
        msg.header.stamp = stamp
        msg.env_id, msg.episode, msg.mode = record.env_id, record.episode, mode
        msg.episode_return, msg.discounted_return = record.episode_return, record.discounted_return
        msg.length, msg.terminated, msg.pole_length = record.length, record.terminated, record.pole_length
        # the physical parameters of the episode, as its step 0 carried them (EnvStep.parameter_names)
        msg.parameter_names, msg.parameter_values = self.episode_parameters.of(record.env_id, record.pole_length)
        msg.training_episodes = record.training_episodes
        self.summary_publisher.publish(msg)
        self.published["summaries"] += 1
        if mode == "eval" and self.get_logger().get_effective_level() <= LoggingSeverity.DEBUG:
            self.get_logger().debug(
                f"eval env {record.env_id} episode {record.episode}: return {record.episode_return:g} "
                f"at pole length {record.pole_length:g}")

    def after_training_episode(self, record):
        n = record.training_episodes
        self.progress.add_return(record.episode_return)
        if self.tensorboard is not None:
            for k, step, scalars in self.curves.episodes_ended([0], [record.episode_return], [record.length], [n]):
                self.tensorboard.write(k, step, scalars)
        if n % self.get_parameter("log_every").value == 0:
            self.get_logger().info(
                f"train episode {n}: return {record.episode_return:g}, mean of last "
                f"{len(self.progress.returns)} {self.progress.running_mean:.1f}, "
                f"{self.progress.steps_per_second():.0f} steps/s")
        every = self.get_parameter("checkpoint_every").value
        max_episodes = self.get_parameter("max_episodes").value
        if max_episodes and n >= max_episodes:
            self.finish_training(n)
        elif every and n % every == 0:
            self.save_checkpoint(f"every {every} episodes")

    def finish_training(self, n: int):
        self.finished = True
        self.save_checkpoint(f"max_episodes {self.get_parameter('max_episodes').value} reached")
        if self.get_parameter("after_training").value == "eval":
            self.set_parameters([Parameter("mode", Parameter.Type.STRING, "eval")])
            self.get_logger().info(f"training finished after {n} episodes; now in eval mode")
            return
        self.get_logger().info(f"training finished after {n} episodes; exiting")
        request_exit(0)

    def on_shutdown(self):
        if self.online.training_episodes != self.saved_at:
            self.save_checkpoint("shutdown")
        # the last summary (and answer) must reach reliable subscribers before the process ends
        if self.tensorboard is not None:
            self.tensorboard.close()
        for publisher in (self.action_publisher, self.summary_publisher, self.metrics_publisher):
            if publisher.get_subscription_count() > 0:
                publisher.wait_for_all_acked(Duration(seconds=1.0))
        self.get_logger().info(
            f"shutting down: {self.online.training_episodes} training episodes, "
            f"{int(self.agents.updates_done[0])} updates; unexpected entries: "
            f"{dict(self.online.counts) or 'none'}; abandoned episodes: {dict(self.online.abandoned) or 'none'}; "
            f"malformed messages: {self.malformed}; refused multi-env messages: {self.refused_vectorised}; "
            f"messages from another environment kind: {self.other_kind}; "
            f"published: {self.published['action entries']} action entries, {self.published['summaries']} summaries, "
            f"{self.published['metrics']} metrics")


def main(args=None):
    raise SystemExit(run(AgentNode, args))


if __name__ == "__main__":
    main()
