"""`rsrl evaluate CHECKPOINT`: the evaluator's pole-length sweep of a checkpoint, in-process.

The same episodes, return by return, as the ROS sweep (eval_node with `sweep_pole_lengths`,
`sweep_episodes`, `sweep_seed`; env_node; agent_node in eval mode from that checkpoint) at the
same seeds and lengths, without ROS and much faster (tests/test_evaluate.py checks it). The rule
both follow (docs/reproducibility.md):
- at level n the env's pole length is set, then the env is reset with seed
  level_seed(sweep_seed, n): environment i's episode seeds are the stream seed
  level_seed + i, and each episode's initial state is gymnasium's reset(seed=episode_seed);
- the frozen policy samples step t of an episode with uniform number t of
  episode_stream(agent seed, episode seed) (rsrl_agent_node.protocol);
- the level counts the first `episodes` episodes that end after that reset, in the order the
  env node ends them (all environments step together; at one step, by environment index).
The loop below makes the env node's calls in its order (node.advance: the environments whose
episode ended at the last step are reset while the others step), so the order in which the
episodes of several environments end is the node's too.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Dict, List, NamedTuple, Sequence

import numpy as np

DEFAULT_LENGTHS = [0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8]


class EvalEpisode(NamedTuple):
    env_id: int
    index: int            # the episode's index within its level and environment (0: the reset's)
    episode_seed: int
    episode_return: float
    length: int


def evaluate_level(policy, kind: str, pole_length: float, episodes: int, reset_seed: int, *,
                   num_envs: int = 1, max_episode_steps: int = 200,
                   length_convention: str = "consistent") -> List[EvalEpisode]:
    """The first `episodes` episodes that end after a reset with `reset_seed` at `pole_length`,
    in the order the env node ends them; `policy` is a protocol.FrozenPolicy."""
    from rsrl_env_node.vector_env import make_vector_env

    env = make_vector_env(kind, num_envs, max_episode_steps, pole_length, length_convention,
                          seed_every_episode=True)
    obs = env.reset(seed=reset_seed).astype(np.float64)
    ids = np.arange(num_envs)
    done = np.zeros(num_envs, dtype=bool)
    total = np.zeros(num_envs)
    index = np.zeros(num_envs, dtype=np.int64)
    out: List[EvalEpisode] = []
    actions = np.zeros(num_envs, dtype=np.int64)
    while True:
        # the agent answers the message: the finished entries with 0 (no draw), the others sampled
        for i in np.flatnonzero(done):
            out.append(EvalEpisode(int(i), int(index[i]), int(env.episode_seed[i]), float(total[i]),
                                   int(env.episode_steps[i])))
            if len(out) == episodes:
                return out
        acting = ~done
        actions[:] = 0
        if acting.any():
            actions[acting] = policy.act_many(ids[acting], obs[acting], env.episode_seed[acting],
                                              env.episode_steps[acting])
        # the env node's advance(): step unless every episode ended, then reset the ended ones
        ending = done.copy()
        if not ending.all():
            step_obs, reward, terminated, truncated = env.step(actions)
            obs[:] = step_obs
            total += np.where(ending, 0.0, reward)
            done = terminated | truncated
        if ending.any():
            obs[ending] = env.reset(mask=ending)[ending]
            total[ending] = 0.0
            index[ending] += 1
            done[ending] = False


def evaluate_checkpoint(checkpoint, lengths: Sequence[float], episodes: int, sweep_seed: int, *,
                        kind: str | None = None, num_envs: int = 1, max_episode_steps: int = 200,
                        length_convention: str = "consistent", greedy: bool = False
                        ) -> Dict[float, List[EvalEpisode]]:
    """{pole length: its counted episodes} of the sweep over `lengths`, as the ROS sweep counts them."""
    import torch

    from rsrl_agent_node.algorithms import load
    from rsrl_agent_node.protocol import FrozenPolicy
    from rsrl_common.env_spec import ENV_SPECS
    from rsrl_eval_node.sweep_plan import level_seed

    torch.set_num_threads(1)
    agents = load(checkpoint)
    if agents.K != 1:
        raise ValueError(f"{checkpoint} holds {agents.K} agents; the agent node (and this command) runs one")
    if agents.continuous:   # evaluate_level steps CartPole/Acrobot (vector_env)
        raise ValueError(f"{checkpoint} is an agent with continuous actions (a Gaussian policy); this command "
                         "evaluates CartPole/Acrobot agents: sweep it with the evaluator node instead "
                         "(eval_node -p sweep_parameter:=NAME -p sweep_values:=[...], docs/nodes.md#sweeps)")
    agents.train = False
    if kind is None:
        kinds = [k for k, spec in ENV_SPECS.items() if spec.observation_size == agents.obs_size]
        kind = kinds[0]
    policy = FrozenPolicy(agents, greedy)
    return {float(length): evaluate_level(policy, kind, float(length), episodes, level_seed(sweep_seed, n),
                                          num_envs=num_envs, max_episode_steps=max_episode_steps,
                                          length_convention=length_convention)
            for n, length in enumerate(lengths)}


def add_arguments(parser) -> None:
    parser.add_argument("checkpoint", type=Path, help="an agent checkpoint (agent_node's checkpoint_dir/agent_*.pt)")
    parser.add_argument("--pole-lengths", type=float, nargs="+", default=DEFAULT_LENGTHS, metavar="L",
                        help="pole lengths in metres, in the sweep's order")
    parser.add_argument("--episodes", type=int, default=100, help="evaluation episodes per pole length")
    parser.add_argument("--sweep-seed", type=int, default=0, help="the evaluator's sweep_seed")
    parser.add_argument("--env", choices=("CartPole", "Acrobot"), default=None,
                        help="environment (default: the one the checkpoint's observation size fits)")
    parser.add_argument("--num-envs", type=int, default=1, help="the env node's num_envs")
    parser.add_argument("--max-episode-steps", type=int, default=200, help="the env node's episode cap")
    parser.add_argument("--length-convention", choices=("consistent", "paper"), default="consistent")
    parser.add_argument("--greedy", action="store_true", help="the agent's greedy parameter")
    parser.add_argument("--json", type=Path, default=None, help="also write every episode's return here")


def main(args) -> int:
    from rsrl_agent_node.algorithms import CheckpointError
    from rsrl_eval_node.report import build_report, to_markdown
    from rsrl_eval_node.sweep_plan import check_sweep_lengths

    reason = check_sweep_lengths(args.pole_lengths)
    if reason is not None or args.episodes < 1 or args.num_envs < 1:
        print(f"rsrl evaluate: --pole-lengths {reason}" if reason else
              "rsrl evaluate: --episodes and --num-envs must be >= 1")
        return 2
    try:
        results = evaluate_checkpoint(args.checkpoint, args.pole_lengths, args.episodes, args.sweep_seed,
                                      kind=args.env, num_envs=args.num_envs,
                                      max_episode_steps=args.max_episode_steps,
                                      length_convention=args.length_convention, greedy=args.greedy)
    except (CheckpointError, ValueError) as error:
        print(f"rsrl evaluate: {error}")
        return 2
    from rsrl_agent_node.algorithms import load
    hyper = load(args.checkpoint).hyperparameters()
    report = build_report({length: [e.episode_return for e in eps] for length, eps in results.items()},
                          (0.1, 0.9), algorithm=str(hyper["algorithm"]), beta=float(hyper["beta"][0]))
    print(to_markdown(report))
    if args.json is not None:
        args.json.write_text(json.dumps({str(length): [e._asdict() for e in eps]
                                         for length, eps in results.items()}, indent=1))
        print(f"episodes: {args.json}")
    return 0
