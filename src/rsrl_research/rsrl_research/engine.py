"""The batched train/test engine of `rsrl sweep` (pure: numpy + torch, no rclpy).

One *group* = one environment x one algorithm. Its agents (learning rates x betas x seeds) are
ONE BatchedAgents batch of the algorithm core (rsrl_agent_node.algorithms), each agent with its
own environment inside ONE VectorEnv of K environments:

    train: act(obs) -> env.step -> observe(...) for all K_train at once (the measuring agents
           and the selection agents, group_spec.py), reset the finished envs; agent k stops
           counting after its own budget (spec.episodes_for(its beta): train_episodes, or the
           group's train_episodes_by_beta): its parameters are snapshotted at that moment (the
           batch keeps stepping it, because the core steps all K together, but nothing it does
           afterwards is used) and its training returns are NaN after it. The batch runs until
           every agent has its episodes.
    test:  the frozen actors of the K measuring agents x `test_episodes` episodes at once
           (selection agents are trained only), one pole
           length at a time: a VectorEnv of K x E environments, the core's actor on
           [K, E, D] observations, actions sampled with the core's counter-based sampler.

Seeds (so that agent k of a batch draws the random numbers of a single-agent run with the same
seed; R-AC's arithmetic is batch-independent too, R-REINFORCE's batched update is not quite,
see ray_sweep.runs_whole):
    agent seed        s = base_seed + seed_index           (same for every lr/beta: common init)
    selection agent   s = base_seed + SELECTION_SEED_OFFSET + j
    training env      gymnasium reset stream of seed TRAIN_ENV_OFFSET + s
    test episode e    env seed and sampling seed evaluation_seed(s, length_index, e)
None of them depends on K or on the position of the agent in the batch.

Resume: `Checkpointer` keeps generation-numbered files (the core's atomic checkpoint of the
agents + an .npz of the engine/env state) and a small progress.json written last (atomically),
which names the generation to resume from. Restoring gives a bit-identical continuation.
"""
from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any, Callable, Dict, Optional, Sequence

import numpy as np

from rsrl_agent_node.local_loop import step as loop_step
from rsrl_agent_node.stop_rule import StopLearningRule

# The engine's parts, importable from here as before: the group and its seeds, the resume state, the
# progress lines.
from .checkpoints import Checkpointer, atomic_savez, atomic_write_json, env_state, restore_env_state  # noqa: F401
from .group_spec import (  # noqa: F401
    _SAMPLING_TAG,
    SELECTION_SEED_OFFSET,
    TRAIN_ENV_OFFSET,
    GroupSpec,
    derive_seed,
    evaluation_seed,
    group_specs,
    make_agents_for,
    make_train_env,
    validate,
)
from .progress import SweepProgress, _fmt  # noqa: F401


class Interrupted(Exception):
    """A stop was requested; the group's state was checkpointed and it can be resumed."""


# The MuJoCo tasks keep their state inside gymnasium/MuJoCo objects that checkpoints.env_state
# does not capture, so a continuous kind's training has no mid-training checkpoint: an interrupted
# training starts again from episode 0. Its testing resumes per test value as for every kind.
CONTINUOUS_NO_RESUME = ("the training of continuous kinds is not checkpointed: an interrupted one "
                        "starts again from episode 0; testing resumes per test value")


def _lost(spec: GroupSpec) -> str:
    return f"; not resumable: {CONTINUOUS_NO_RESUME}" if spec.continuous else ""


# ------------------------------------------------------------------ training
def train_group(spec: GroupSpec, ckpt: Checkpointer, progress: Optional[SweepProgress] = None,
                stop: Callable[[], bool] = lambda: False,
                stop_after_episodes: Optional[int] = None, curves: Optional[Callable] = None) -> Dict[str, Any]:
    """Train (or resume training) the group's batch; returns the training result arrays.

    stop(): polled after every batched step; when True the state is checkpointed and
    Interrupted raised. stop_after_episodes (tests): stop once every agent has that many.
    curves(spec, counts, agents) (tensorboard_log.SweepTensorBoard): called when training starts
    or resumes; what it returns sees every step (after_step) and every episode end (episodes_ended).
    """
    import torch

    rows = spec.training_agents()          # measuring agents, then selection agents (group_spec.py)
    K, N = len(rows), spec.max_train_episodes
    budget = spec.budgets()                # agent k trains budget[k] episodes; NaN after them
    saved = ckpt.read()
    if saved is not None and saved.get("phase") != "train":
        return _load_train_result(ckpt)
    if saved is not None and spec.continuous:
        raise RuntimeError(f"{spec.name}: {ckpt.dir} holds an unfinished training of a continuous kind, which "
                           f"cannot resume ({CONTINUOUS_NO_RESUME}); delete the folder or use another --out")
    if saved is not None:  # resume
        agents = ckpt.load_agents(saved)
        st = ckpt.load_arrays(saved)
        env, _ = make_train_env(spec, [r["seed"] for r in rows])
        restore_env_state(env, {"arrays": {k[4:]: v for k, v in st.items() if k.startswith("env:")},
                                "rngs": saved["env_rngs"]})
        returns, lengths, count = st["returns"], st["lengths"], st["count"]
        final_actor = torch.from_numpy(st["final_actor"])
        final_critic = torch.from_numpy(st["final_critic"]) if "final_critic" in st else None
        obs, steps, elapsed0 = st["obs"], int(saved["agent_steps"]), float(saved["elapsed"])
    else:
        agents = make_agents_for(spec)
        env, obs = make_train_env(spec, [r["seed"] for r in rows])
        returns = np.full((K, N), np.nan)
        lengths = np.zeros((K, N), dtype=np.int32)
        count = np.zeros(K, dtype=np.int64)
        final_actor = agents.actor.flat.detach().clone()
        final_critic = agents.critic.flat.detach().clone() if agents.has_critic else None
        steps, elapsed0 = 0, 0.0

    def checkpoint(phase="train"):
        if spec.continuous:   # nothing to resume from: the training restarts (CONTINUOUS_NO_RESUME)
            return
        arrays = {"returns": returns, "lengths": lengths, "count": count, "obs": obs,
                  "final_actor": final_actor.numpy()}
        if final_critic is not None:
            arrays["final_critic"] = final_critic.numpy()
        ckpt.write({"phase": phase, "group": spec.name, "spec": spec.to_dict(), "agent_steps": steps,
                    "elapsed": elapsed0 + time.monotonic() - t0, "episodes_done": int(count.sum())},
                   agents=agents, arrays=arrays, env=env)

    # the authors' stop-learning rule, replayed from the recorded returns on a resume
    rule = StopLearningRule(K, spec.cut_lr, spec.return_range, spec.goal)
    for k in range(K):
        for i in range(int(count[k])):
            if rule.add(k, float(returns[k, i])):
                agents.stop_learning(np.arange(K) == k)
    t0 = time.monotonic()
    next_ckpt = (int(count.mean()) // spec.checkpoint_every + 1) * spec.checkpoint_every
    label = f"{spec.name} train"
    log = curves(spec, count, agents) if curves is not None else None
    total = int(budget.sum())
    while not bool((count >= budget).all()):
        obs, reward, terminated, truncated = loop_step(agents, env, obs)
        if log is not None:
            log.after_step(agents)
        steps += int((count < budget).sum())
        done = terminated | truncated
        if done.any():
            ids = np.flatnonzero(done & (count < budget))
            if len(ids):
                returns[ids, count[ids]] = agents.last_episode_return.numpy()[ids]
                lengths[ids, count[ids]] = agents.last_episode_length.numpy()[ids]
                count[ids] += 1
                if log is not None:
                    log.episodes_ended(ids, returns[ids, count[ids] - 1], lengths[ids, count[ids] - 1], count[ids])
                for k in ids.tolist():
                    if rule.add(k, float(returns[k, count[k] - 1])):
                        agents.stop_learning(np.arange(K) == k)
                fin = ids[count[ids] == budget[ids]]
                if len(fin):  # this agent's training is over: keep its parameters as they are now
                    final_actor[fin] = agents.actor.flat.detach()[fin]
                    if final_critic is not None:
                        final_critic[fin] = agents.critic.flat.detach()[fin]
            if progress:
                progress(label, count.sum(), total, steps, elapsed0 + time.monotonic() - t0,
                         slowest=float((count / budget).min()))
            if count.mean() >= next_ckpt:
                checkpoint()
                next_ckpt += spec.checkpoint_every
            if stop_after_episodes is not None and bool((count >= np.minimum(budget, stop_after_episodes)).all()):
                checkpoint()
                raise Interrupted(f"{spec.name}: stopped after {stop_after_episodes} episodes (test hook)"
                                  + _lost(spec))
        if stop():
            checkpoint()
            raise Interrupted(f"{spec.name}: training interrupted at {int(count.sum())}/{total} episodes" + _lost(spec))
    elapsed = elapsed0 + time.monotonic() - t0
    if progress:
        progress(label, count.sum(), total, steps, elapsed, force=True, slowest=1.0)
    # the trained agents: every row as it was at the end of that agent's last training episode
    sd = agents.state_dict()
    sd["actor"] = final_actor.clone()
    if final_critic is not None:
        sd["critic"] = final_critic.clone()
    agents.load_state_dict(sd)
    agents.abandon_episode()
    from rsrl_agent_node.algorithms import save

    save(agents, ckpt.dir / "trained.pt")
    atomic_savez(ckpt.dir / "train_returns.npz", returns=returns, lengths=lengths,
                 stopped_at_episode=rule.stopped_at_episode)
    result = {"train_seconds": elapsed, "train_agent_steps": steps}
    atomic_write_json(ckpt.dir / "train_timing.json", result)
    ckpt.write({"phase": "test", "group": spec.name, "spec": spec.to_dict(), "lengths_done": 0,
                "agent_steps": steps, "elapsed": elapsed})
    return _load_train_result(ckpt)


def _load_train_result(ckpt: Checkpointer) -> Dict[str, Any]:
    with np.load(ckpt.dir / "train_returns.npz") as z:
        out = {"returns": z["returns"], "lengths": z["lengths"],
               "stopped_at_episode": z["stopped_at_episode"] if "stopped_at_episode" in z.files
               else np.full(z["returns"].shape[0], -1)}
    out.update(json.loads((ckpt.dir / "train_timing.json").read_text()))
    return out


# ------------------------------------------------------------------ testing
def evaluation_returns(agents, spec: GroupSpec, seeds: Sequence[int], length_index: int,
                 max_envs: int = 200_000, counter: Optional[Dict[str, int]] = None) -> np.ndarray:
    """Returns [K, E] of the frozen actors of `agents` at spec.test_lengths[length_index].

    Agent k's episode e uses env seed and sampling seed evaluation_seed(seeds[k], length_index, e),
    so the result of an agent does not depend on which other agents are in the batch or on
    max_envs (agents are processed in chunks of at most max_envs environments).
    """
    import torch

    from rsrl_agent_node.algorithms.rng import choose_actions, mixed_seeds, uniform_block
    from rsrl_env_node.vector_env import make_vector_env

    if spec.continuous:
        return _continuous_evaluation_returns(agents, spec, seeds, length_index, counter=counter)
    K, E = len(seeds), spec.test_episodes
    length = spec.test_lengths[length_index]
    per_chunk = max(1, max_envs // E)
    out = np.zeros((K, E))
    for k0 in range(0, K, per_chunk):
        ks = np.arange(k0, min(K, k0 + per_chunk))
        n = len(ks) * E
        env = make_vector_env(spec.env, n, spec.max_episode_steps, length, spec.length_convention)
        for j, k in enumerate(ks.tolist()):
            mask = np.zeros(n, dtype=bool)
            mask[j * E:(j + 1) * E] = True
            env.reset(seed=evaluation_seed(seeds[k], length_index, 0) - j * E, mask=mask)
        obs = env.reset(mask=np.zeros(n, dtype=bool))  # current observations of all
        row_seed = mixed_seeds(np.array([evaluation_seed(seeds[k], length_index, e) ^ _SAMPLING_TAG
                                         for k in ks.tolist() for e in range(E)], dtype=np.int64))
        alive = np.ones(n, dtype=bool)
        total = np.zeros(n)
        idx = torch.as_tensor(ks, dtype=torch.int64)
        t = 0
        with torch.no_grad():
            while alive.any():
                x = torch.from_numpy(np.where(alive[:, None], obs, 0.0).astype(np.float64))
                logits = agents.actor(x.reshape(len(ks), E, -1), idx).reshape(n, -1)
                p = torch.softmax(logits, dim=-1).numpy()
                u = uniform_block(row_seed, np.full(n, t, dtype=np.int64), 1)[:, 0]
                a = choose_actions(p, u, greedy=spec.test_policy == "greedy")
                obs, reward, terminated, truncated = env.step(a)
                total += np.where(alive, reward, 0.0)
                if counter is not None:
                    counter["agent_steps"] = counter.get("agent_steps", 0) + int(alive.sum())
                alive &= ~(terminated | truncated)
                t += 1
        out[ks] = total.reshape(len(ks), E)
    return out


def _continuous_evaluation_returns(agents, spec: GroupSpec, seeds: Sequence[int], value_index: int,
                                   max_envs: int = 2_000, counter: Optional[Dict[str, int]] = None) -> np.ndarray:
    """evaluation_returns for a continuous kind: K x E environments with spec.sweep_parameter at
    spec.test_values[value_index]; agent k's episode e: env seed and sampling seed
    evaluation_seed(seeds[k], value_index, e) (a Gaussian sample from uniforms of that stream, one
    per action dimension per step; greedy: the mean). Actions are clipped to the bounds."""
    import torch

    from rsrl_agent_node.algorithms.rng import mixed_seeds, uniform_block

    from .group_spec import make_parameter_env

    K, E = len(seeds), spec.test_episodes
    value = spec.test_lengths[value_index]
    per_chunk = max(1, max_envs // E)
    d = agents.policy.out_size
    out = np.zeros((K, E))
    for k0 in range(0, K, per_chunk):
        ks = np.arange(k0, min(K, k0 + per_chunk))
        n = len(ks) * E
        env = make_parameter_env(spec, n, value)
        for j, k in enumerate(ks.tolist()):
            mask = np.zeros(n, dtype=bool)
            mask[j * E:(j + 1) * E] = True
            obs = env.reset(seed=evaluation_seed(seeds[k], value_index, 0) - j * E, mask=mask)
        row_seed = mixed_seeds(np.array([evaluation_seed(seeds[k], value_index, e) ^ _SAMPLING_TAG
                                         for k in ks.tolist() for e in range(E)], dtype=np.int64))
        idx = torch.as_tensor(ks, dtype=torch.int64)
        log_std = agents.actor.log_std[idx].detach().numpy()            # [k, 1, d]
        log_std = np.repeat(log_std.reshape(len(ks), 1, d), E, axis=1).reshape(n, d)
        alive = np.ones(n, dtype=bool)
        total = np.zeros(n)
        t = 0
        with torch.no_grad():
            while alive.any():
                x = torch.from_numpy(np.where(alive[:, None], obs, 0.0).astype(np.float64))
                mean = agents.actor(x.reshape(len(ks), E, -1), idx).reshape(n, d).numpy()
                u = uniform_block(row_seed, np.full(n, t * d, dtype=np.int64), d)
                a = agents.policy.sample(mean, log_std, u, greedy=spec.test_policy == "greedy")
                obs, reward, terminated, truncated = env.step(agents.policy.for_env(a).astype(np.float32))
                total += np.where(alive, reward, 0.0)
                if counter is not None:
                    counter["agent_steps"] = counter.get("agent_steps", 0) + int(alive.sum())
                alive &= ~(np.asarray(terminated, dtype=bool) | np.asarray(truncated, dtype=bool))
                t += 1
        out[ks] = total.reshape(len(ks), E)
    return out


def evaluation_group(spec: GroupSpec, ckpt: Checkpointer, progress: Optional[SweepProgress] = None,
               stop: Callable[[], bool] = lambda: False) -> Dict[str, Any]:
    """Test the trained measuring agents at every test length (resumable per length); returns [K, L, E].

    The selection agents (rows K .. K_train-1 of trained.pt) are not tested: only their training
    returns are used (to choose each beta's lr)."""
    from rsrl_agent_node.algorithms import load

    saved = ckpt.read()
    if saved is None:
        raise RuntimeError(f"{spec.name}: nothing to test, the group has not been trained in {ckpt.dir}")
    rows = spec.agents()
    K, L, E = len(rows), len(spec.test_lengths), spec.test_episodes
    path = ckpt.dir / "test_returns.npz"
    if saved["phase"] == "done":
        with np.load(path) as z:
            return {"returns": z["returns"], **json.loads((ckpt.dir / "test_timing.json").read_text())}
    agents = load(ckpt.dir / "trained.pt")
    agents.train = False
    done_l = int(saved.get("lengths_done", 0))
    if done_l:
        with np.load(path) as z:
            out = z["returns"]
        elapsed0 = float(saved.get("test_elapsed", 0.0))
    else:
        out, elapsed0 = np.full((K, L, E), np.nan), 0.0
    t0 = time.monotonic()
    seeds = [r["seed"] for r in rows]
    counter = {"agent_steps": 0}
    for li in range(done_l, L):
        if stop():
            raise Interrupted(f"{spec.name}: testing interrupted after {li}/{L} lengths")
        out[:, li] = evaluation_returns(agents, spec, seeds, li, counter=counter)
        atomic_savez(path, returns=out)
        elapsed = elapsed0 + time.monotonic() - t0
        ckpt.write({**saved, "lengths_done": li + 1, "test_elapsed": elapsed,
                    "test_agent_steps": int(saved.get("test_agent_steps", 0)) + counter["agent_steps"]})
        if progress:
            progress(f"{spec.name} test {spec.parameter_symbol}={spec.test_lengths[li]:g}", (li + 1) * K * E, L * K * E,
                     counter["agent_steps"], time.monotonic() - t0, force=True)
    elapsed = elapsed0 + time.monotonic() - t0
    timing = {"test_seconds": elapsed, "test_episodes_total": K * L * E,
              "test_agent_steps": int(saved.get("test_agent_steps", 0)) + counter["agent_steps"]}
    atomic_write_json(ckpt.dir / "test_timing.json", timing)
    ckpt.write({**saved, "phase": "done", "lengths_done": L, "test_elapsed": elapsed})
    for p in ckpt.dir.glob("agents-*.pt"):
        p.unlink(missing_ok=True)
    for p in ckpt.dir.glob("state-*.npz"):
        p.unlink(missing_ok=True)
    return {"returns": out, **timing}


def check_group_dir(spec: GroupSpec, group_dir: Path) -> None:
    """Claim group_dir for spec: write its spec.json, or refuse a folder holding another configuration."""
    group_dir.mkdir(parents=True, exist_ok=True)
    spec_path = group_dir / "spec.json"
    if spec_path.is_file():   # (a spec.json from before a setting existed: that setting's default)
        old = json.loads(json.dumps(GroupSpec(**json.loads(spec_path.read_text())).to_dict()))
        if old != json.loads(json.dumps(spec.to_dict())):
            raise ValueError(f"{group_dir} holds a run with a different configuration; use another --out "
                             f"(differences: {_diff(old, spec.to_dict())})")
    else:
        atomic_write_json(spec_path, spec.to_dict())


def run_group(spec: GroupSpec, group_dir: Path, progress: Optional[SweepProgress] = None,
              stop: Callable[[], bool] = lambda: False,
              stop_after_episodes: Optional[int] = None, curves: Optional[Callable] = None) -> Dict[str, Any]:
    """Train then test one group in group_dir (resuming whatever is there). Returns arrays + timing."""
    group_dir = Path(group_dir)
    check_group_dir(spec, group_dir)
    ckpt = Checkpointer(group_dir)
    train = train_group(spec, ckpt, progress, stop, stop_after_episodes, curves)
    test = evaluation_group(spec, ckpt, progress, stop)
    return {"spec": spec, "agents": spec.agents(), "selection_agents": spec.selection_agents(),
            "train_returns": train["returns"],
            "train_lengths": train["lengths"], "test_returns": test["returns"],
            "train_seconds": train["train_seconds"], "train_agent_steps": train["train_agent_steps"],
            "test_seconds": test["test_seconds"]}


def _diff(a: Dict[str, Any], b: Dict[str, Any]) -> str:
    b = json.loads(json.dumps(b))
    keys = sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))
    return ", ".join(f"{k}: {a.get(k)!r} -> {b.get(k)!r}" for k in keys)
