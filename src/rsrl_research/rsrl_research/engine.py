"""The batched train/test engine of `rsrl sweep` (pure: numpy + torch, no rclpy).

One *group* = one environment x one algorithm. Its agents (learning rates x betas x seeds) are
ONE BatchedAgents batch of the algorithm core (rsrl_agent_node.algorithms), each agent with its
own environment inside ONE VectorEnv of K environments:

    train: act(obs) -> env.step -> observe(...) for all K at once, reset the finished envs;
           agent k stops counting after its `train_episodes`-th episode: its parameters are
           snapshotted at that moment (the batch keeps stepping it, because the core steps all
           K together, but nothing it does afterwards is used).
    test:  the frozen actors of all K agents x `test_episodes` episodes at once, one pole
           length at a time: a VectorEnv of K x E environments, the core's actor on
           [K, E, D] observations, actions sampled with the core's counter-based sampler.

Seeds (so that agent k of a batch draws the random numbers of a single-agent run with the same
seed; R-AC's arithmetic is batch-independent too, R-REINFORCE's batched update is not quite,
see ray_sweep.runs_whole):
    agent seed        s = base_seed + seed_index           (same for every lr/beta: common init)
    training env      gymnasium reset stream of seed TRAIN_ENV_OFFSET + s
    test episode e    env seed and sampling seed test_seed(s, length_index, e)
None of them depends on K or on the position of the agent in the batch.

Resume: `Checkpointer` keeps generation-numbered files (the core's atomic checkpoint of the
agents + an .npz of the engine/env state) and a small progress.json written last (atomically),
which names the generation to resume from. Restoring gives a bit-identical continuation.
"""
from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable, Dict, List, Optional, Sequence

import numpy as np

from rsrl_agent_node.local_loop import step as loop_step
from rsrl_agent_node.stop_rule import StopLearningRule
from rsrl_common.atomic_file import atomic_write_bytes

TRAIN_ENV_OFFSET = 1 << 32
_TEST_OFFSET = 1 << 48
_SAMPLING_TAG = 0x5EED5A3D


def derive_seed(base_seed: int, seed_index: int) -> int:
    """The agent seed of seed index j: base_seed + j (non-negative; shared by all lrs/betas)."""
    s = int(base_seed) + int(seed_index)
    if s < 0:
        raise ValueError(f"seeds must be non-negative, got base {base_seed} + index {seed_index}")
    return s


def test_seed(agent_seed: int, length_index: int, episode: int) -> int:
    """Env/sampling seed of test episode `episode` at test length number `length_index`."""
    return _TEST_OFFSET + ((int(agent_seed) * 64 + int(length_index)) << 20) + int(episode)


@dataclass
class GroupSpec:
    """Everything one batch (one env x one algorithm) needs; built from a preset by group_specs()."""

    env: str
    algorithm: str
    hidden: int
    betas: List[float]
    lrs: List[float]
    seeds: int
    base_seed: int
    train_episodes: int
    test_episodes: int
    test_lengths: List[float]
    nominal_length: float
    max_episode_steps: int
    length_convention: str
    gamma: float = 0.99
    critic_lr_ratio: float = 1.0
    variant: str = "paper"          # r_ac: "paper" (Alg. 2) or "authors" (their released update)
    critic_hidden: int = 0          # critic width (0: the same as hidden)
    lr_decay_episodes: float = 0.0  # step sizes alpha / (1 + n / tau) after n episodes (0: constant)
    cut_lr: int = -1                # the authors' stop-learning rule (stop_rule.py); -1 = never stop
    goal: float = 200.0             # ... its goal (cut_lr = 1) and the return range it measures plateaus in
    return_range: float = 200.0
    weight_form: str = "alg1"
    selection_window: int = 100
    moving_average: int = 100
    test_policy: str = "sample"
    checkpoint_every: int = 100
    bb_lengths: List[float] = field(default_factory=list)
    extreme_lengths: List[float] = field(default_factory=list)
    threshold: float = 0.0
    # a registered algorithm's own parameters (its extra_parameters, e.g. entropy_coef), from the
    # preset group's "parameters"
    algorithm_parameters: Dict[str, Any] = field(default_factory=dict)

    @property
    def name(self) -> str:
        return f"{self.env.lower()}_{self.algorithm}"

    def agents(self) -> List[Dict[str, Any]]:
        """Agent k's configuration; order: lr (outer), beta, seed index (inner)."""
        rows: List[Dict[str, Any]] = []
        for lr in self.lrs:
            for beta in self.betas:
                for j in range(self.seeds):
                    rows.append({"agent": len(rows), "algorithm": self.algorithm, "beta": float(beta),
                                 "lr": float(lr), "seed_index": j, "seed": derive_seed(self.base_seed, j)})
        return rows

    @property
    def K(self) -> int:
        return len(self.lrs) * len(self.betas) * self.seeds

    def to_dict(self) -> Dict[str, Any]:
        return asdict(self)


def group_specs(preset: Dict[str, Any], envs: Optional[Sequence[str]] = None,
                algorithms: Optional[Sequence[str]] = None) -> List[GroupSpec]:
    """The groups of a preset (optionally only some envs / algorithms), validated."""
    from rsrl_agent_node.algorithms import canonical_algorithm

    envs = list(envs or preset.get("default_envs") or preset["envs"])
    specs = []
    for env in envs:
        if env not in preset["envs"]:
            raise ValueError(f"environment {env!r} is not in the preset (has {sorted(preset['envs'])})")
        e = preset["envs"][env]
        wanted = [canonical_algorithm(a) for a in algorithms] if algorithms else list(e["groups"])
        for alg in wanted:
            if alg not in e["groups"]:
                raise ValueError(f"algorithm {alg!r} is not in the preset for {env} (has {sorted(e['groups'])})")
            g = e["groups"][alg]
            spec = GroupSpec(
                env=env, algorithm=alg, hidden=int(g.get("hidden", e["hidden"])),
                betas=[float(b) for b in g["betas"]], lrs=[float(x) for x in g["lrs"]],
                seeds=int(preset["seeds"]), base_seed=int(preset["base_seed"]),
                train_episodes=int(preset["train_episodes"]), test_episodes=int(preset["test_episodes"]),
                test_lengths=[float(x) for x in e["test_lengths"]], nominal_length=float(e["nominal_length"]),
                max_episode_steps=int(preset["max_episode_steps"]),
                length_convention=str(preset["length_convention"]), gamma=float(preset["gamma"]),
                critic_lr_ratio=float(g.get("critic_lr_ratio", preset["critic_lr_ratio"])),
                variant=str(g.get("variant", preset.get("variant", "paper"))) if alg == "r_ac" else "paper",
                critic_hidden=int(g.get("critic_hidden", 0)),
                lr_decay_episodes=float(g.get("lr_decay_episodes", preset.get("lr_decay_episodes", 0.0))),
                cut_lr=int(e.get("cut_lr", -1) if preset.get("stop_learning_rule") else -1),
                goal=float(e.get("goal", 0.0)), return_range=float(preset["max_episode_steps"]),
                weight_form=str(preset.get("weight_form", "alg1")),
                selection_window=int(preset["selection_window"]), moving_average=int(preset["moving_average"]),
                test_policy=str(preset["test_policy"]), checkpoint_every=int(preset["checkpoint_every"]),
                bb_lengths=[float(x) for x in e.get("bb_lengths", [])],
                extreme_lengths=[float(x) for x in e.get("extreme_lengths", [])],
                threshold=float(e.get("threshold", 0.0)),
                algorithm_parameters=dict(g.get("parameters", {})))
            validate(spec)
            specs.append(spec)
    return specs


def validate(spec: GroupSpec) -> None:
    from rsrl_env_node.vector_env import LENGTH_CONVENTIONS, check_pole_length

    problems = []
    if spec.seeds < 1 or spec.train_episodes < 1 or spec.test_episodes < 1:
        problems.append("seeds, train_episodes and test_episodes must be >= 1")
    if spec.test_episodes > (1 << 20):
        problems.append("test_episodes must be <= 2^20")
    if not spec.betas or not spec.lrs:
        problems.append("betas and lrs must not be empty")
    if any(lr <= 0 or not math.isfinite(lr) for lr in spec.lrs):
        problems.append(f"learning rates must be positive, got {spec.lrs}")
    if spec.length_convention not in LENGTH_CONVENTIONS:
        problems.append(f"length_convention must be one of {LENGTH_CONVENTIONS}")
    if spec.variant not in ("paper", "authors") or (spec.variant == "authors" and spec.algorithm != "r_ac"):
        problems.append(f"variant must be 'paper', or 'authors' for r_ac, got {spec.variant!r}")
    if spec.cut_lr not in (-1, 0, 1):
        problems.append(f"cut_lr must be -1, 0 or 1, got {spec.cut_lr}")
    if spec.test_policy not in ("sample", "greedy"):
        problems.append("test_policy must be 'sample' or 'greedy'")
    if spec.max_episode_steps < 1:
        problems.append("max_episode_steps must be >= 1")
    for length in [spec.nominal_length, *spec.test_lengths]:
        reason = check_pole_length(spec.env, length)
        if reason:
            problems.append(reason)
    if spec.nominal_length not in spec.test_lengths:
        problems.append(f"the nominal length {spec.nominal_length} must be one of the test lengths")
    if problems:
        raise ValueError(f"group {spec.name}: " + "; ".join(problems))


def make_agents_for(spec: GroupSpec):
    from rsrl_agent_node.algorithms import make_agents, parameters_of
    from rsrl_env_node.vector_env import make_vector_env

    probe = make_vector_env(spec.env, 1)
    rows = spec.agents()
    lr = [r["lr"] for r in rows]
    # the preset's settings that this algorithm uses (weight_form, critic_*, variant are preset-wide)
    options = {"lr_critic": [spec.critic_lr_ratio * x for x in lr], "critic_hidden": spec.critic_hidden or None,
               "weight_form": spec.weight_form, "variant": spec.variant,
               "reward_sign": 1.0 if spec.env == "CartPole" else -1.0, **spec.algorithm_parameters}
    uses = parameters_of(spec.algorithm, spec.variant)
    return make_agents(spec.algorithm, probe.observation_size, probe.num_actions, spec.hidden,
                       beta=[r["beta"] for r in rows], gamma=spec.gamma, lr_actor=lr, seed=[r["seed"] for r in rows],
                       lr_decay_episodes=spec.lr_decay_episodes,
                       **{k: v for k, v in options.items() if k in uses or k in spec.algorithm_parameters})


def make_train_env(spec: GroupSpec, seeds: Sequence[int]):
    """One VectorEnv with env k on the reset stream of seed TRAIN_ENV_OFFSET + seeds[k]."""
    from rsrl_env_node.vector_env import make_vector_env

    env = make_vector_env(spec.env, len(seeds), spec.max_episode_steps, spec.nominal_length,
                          spec.length_convention)
    obs = None
    for k, s in enumerate(seeds):  # reset(seed=x) seeds env i with x + i: aim env k at its own seed
        mask = np.zeros(len(seeds), dtype=bool)
        mask[k] = True
        obs = env.reset(seed=TRAIN_ENV_OFFSET + int(s) - k, mask=mask)
    return env, obs


# ------------------------------------------------------------------ env state (for resume)
def env_state(env) -> Dict[str, Any]:
    """Every array and RNG state of a VectorEnv: {"arrays": {name: ndarray}, "rngs": json-able}."""
    arrays, rngs = {}, {}
    for name, value in vars(env).items():
        if isinstance(value, np.ndarray):
            arrays[name] = value.copy()
        elif isinstance(value, dict) and value and all(isinstance(v, np.ndarray) for v in value.values()):
            for key, v in value.items():
                arrays[f"{name}/{key}"] = v.copy()
        elif isinstance(value, list) and any(isinstance(g, np.random.Generator) for g in value):
            rngs[name] = [None if g is None else g.bit_generator.state for g in value]
    return {"arrays": arrays, "rngs": rngs}


def restore_env_state(env, state: Dict[str, Any]) -> None:
    for name, value in state["arrays"].items():
        if "/" in name:
            outer, key = name.split("/", 1)
            getattr(env, outer)[key] = value.copy()
        else:
            setattr(env, name, value.copy())
    for name, states in state["rngs"].items():
        gens: List[Any] = []   # torch.Generator or None
        for st in states:
            if st is None:
                gens.append(None)
                continue
            g = np.random.Generator(getattr(np.random, st["bit_generator"])())
            g.bit_generator.state = st
            gens.append(g)
        setattr(env, name, gens)


# ------------------------------------------------------------------ atomic files
def atomic_write_json(path: Path, obj: Any) -> None:
    atomic_write_bytes(path, (json.dumps(obj, indent=1) + "\n").encode())


def atomic_savez(path: Path, **arrays) -> None:
    import io

    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    atomic_write_bytes(path, buf.getvalue())


class Checkpointer:
    """Generation-numbered checkpoints in `directory`; progress.json (written last) names the current one."""

    def __init__(self, directory: Path):
        self.dir = Path(directory)
        self.progress_path = self.dir / "progress.json"

    def read(self) -> Optional[Dict[str, Any]]:
        if not self.progress_path.is_file():
            return None
        return json.loads(self.progress_path.read_text())

    def write(self, progress: Dict[str, Any], agents=None, arrays: Optional[Dict[str, np.ndarray]] = None,
              env=None) -> None:
        from rsrl_agent_node.algorithms import save

        old = self.read() or {}
        gen = int(old.get("generation", 0)) + 1
        progress = dict(progress, generation=gen)
        if agents is not None:
            save(agents, self.dir / f"agents-{gen:06d}.pt")
            progress["agents_file"] = f"agents-{gen:06d}.pt"
        if arrays is not None or env is not None:
            payload = dict(arrays or {})
            if env is not None:
                st = env_state(env)
                payload.update({f"env:{k}": v for k, v in st["arrays"].items()})
                progress["env_rngs"] = st["rngs"]
            atomic_savez(self.dir / f"state-{gen:06d}.npz", **payload)
            progress["state_file"] = f"state-{gen:06d}.npz"
        atomic_write_json(self.progress_path, progress)
        keep = {progress.get("agents_file"), progress.get("state_file")}
        for p in self.dir.glob("*-*.pt"):
            if p.name not in keep:
                p.unlink(missing_ok=True)
        for p in self.dir.glob("state-*.npz"):
            if p.name not in keep:
                p.unlink(missing_ok=True)

    def load_agents(self, progress):
        from rsrl_agent_node.algorithms import load

        return load(self.dir / progress["agents_file"])

    def load_arrays(self, progress) -> Dict[str, np.ndarray]:
        with np.load(self.dir / progress["state_file"]) as z:
            return {k: z[k] for k in z.files}


# ------------------------------------------------------------------ progress output
class SweepProgress:
    """Rate-limited progress lines: phase, episodes done / total, agent-steps/s, ETA."""

    def __init__(self, stream=None, period: float = 10.0):
        import sys

        self.stream = stream if stream is not None else sys.stderr
        self.period = float(period)
        self._last = 0.0

    def __call__(self, label: str, done: float, total: float, agent_steps: int, elapsed: float,
                 force: bool = False, slowest: Optional[float] = None) -> None:
        """slowest: the fraction of its episodes the slowest agent has done. The batch steps until
        that agent finishes, so the ETA follows it (from the mean the ETA stalls in the tail,
        when the agents that fail -- long Acrobot episodes -- are all that is left)."""
        now = time.monotonic()
        if not force and now - self._last < self.period:
            return
        self._last = now
        rate = agent_steps / elapsed if elapsed > 0 else 0.0
        frac = done / total if total else 1.0
        ahead = frac if slowest is None else slowest
        eta = elapsed * (1 - ahead) / ahead if ahead > 0 else float("nan")
        behind = "" if slowest is None else f", slowest agent {100 * slowest:.0f}%"
        print(f"[{label}] {int(done)}/{int(total)} episodes ({100 * frac:.1f}%){behind}, "
              f"{rate:,.0f} agent-steps/s, elapsed {_fmt(elapsed)}, ETA {_fmt(eta)}",
              file=self.stream, flush=True)


def _fmt(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "?"
    seconds = int(round(seconds))
    return f"{seconds // 3600}h{seconds // 60 % 60:02d}m{seconds % 60:02d}s" if seconds >= 3600 \
        else f"{seconds // 60}m{seconds % 60:02d}s"


class Interrupted(Exception):
    """A stop was requested; the group's state was checkpointed and it can be resumed."""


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

    rows = spec.agents()
    K, N = len(rows), spec.train_episodes
    saved = ckpt.read()
    if saved is not None and saved.get("phase") != "train":
        return _load_train_result(ckpt)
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
    while not bool((count >= N).all()):
        obs, reward, terminated, truncated = loop_step(agents, env, obs)
        if log is not None:
            log.after_step(agents)
        steps += int((count < N).sum())
        done = terminated | truncated
        if done.any():
            ids = np.flatnonzero(done & (count < N))
            if len(ids):
                returns[ids, count[ids]] = agents.last_episode_return.numpy()[ids]
                lengths[ids, count[ids]] = agents.last_episode_length.numpy()[ids]
                count[ids] += 1
                if log is not None:
                    log.episodes_ended(ids, returns[ids, count[ids] - 1], lengths[ids, count[ids] - 1], count[ids])
                for k in ids.tolist():
                    if rule.add(k, float(returns[k, count[k] - 1])):
                        agents.stop_learning(np.arange(K) == k)
                fin = ids[count[ids] == N]
                if len(fin):  # this agent's training is over: keep its parameters as they are now
                    final_actor[fin] = agents.actor.flat.detach()[fin]
                    if final_critic is not None:
                        final_critic[fin] = agents.critic.flat.detach()[fin]
            if progress:
                progress(label, count.sum(), K * N, steps, elapsed0 + time.monotonic() - t0,
                         slowest=float(count.min()) / N)
            if count.mean() >= next_ckpt:
                checkpoint()
                next_ckpt += spec.checkpoint_every
            if stop_after_episodes is not None and bool((count >= stop_after_episodes).all()):
                checkpoint()
                raise Interrupted(f"{spec.name}: stopped after {stop_after_episodes} episodes (test hook)")
        if stop():
            checkpoint()
            raise Interrupted(f"{spec.name}: training interrupted at {int(count.sum())}/{K * N} episodes")
    elapsed = elapsed0 + time.monotonic() - t0
    if progress:
        progress(label, count.sum(), K * N, steps, elapsed, force=True, slowest=1.0)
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
def test_returns(agents, spec: GroupSpec, seeds: Sequence[int], length_index: int,
                 max_envs: int = 200_000, counter: Optional[Dict[str, int]] = None) -> np.ndarray:
    """Returns [K, E] of the frozen actors of `agents` at spec.test_lengths[length_index].

    Agent k's episode e uses env seed and sampling seed test_seed(seeds[k], length_index, e),
    so the result of an agent does not depend on which other agents are in the batch or on
    max_envs (agents are processed in chunks of at most max_envs environments).
    """
    import torch

    from rsrl_agent_node.algorithms.rng import choose_actions, mixed_seeds, uniform_block
    from rsrl_env_node.vector_env import make_vector_env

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
            env.reset(seed=test_seed(seeds[k], length_index, 0) - j * E, mask=mask)
        obs = env.reset(mask=np.zeros(n, dtype=bool))  # current observations of all
        row_seed = mixed_seeds(np.array([test_seed(seeds[k], length_index, e) ^ _SAMPLING_TAG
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


def test_group(spec: GroupSpec, ckpt: Checkpointer, progress: Optional[SweepProgress] = None,
               stop: Callable[[], bool] = lambda: False) -> Dict[str, Any]:
    """Test the trained agents at every test length (resumable per length); returns [K, L, E]."""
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
        out[:, li] = test_returns(agents, spec, seeds, li, counter=counter)
        atomic_savez(path, returns=out)
        elapsed = elapsed0 + time.monotonic() - t0
        ckpt.write({**saved, "lengths_done": li + 1, "test_elapsed": elapsed,
                    "test_agent_steps": int(saved.get("test_agent_steps", 0)) + counter["agent_steps"]})
        if progress:
            progress(f"{spec.name} test l={spec.test_lengths[li]:g}", (li + 1) * K * E, L * K * E,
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
    if spec_path.is_file():
        old = json.loads(spec_path.read_text())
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
    test = test_group(spec, ckpt, progress, stop)
    return {"spec": spec, "agents": spec.agents(), "train_returns": train["returns"],
            "train_lengths": train["lengths"], "test_returns": test["returns"],
            "train_seconds": train["train_seconds"], "train_agent_steps": train["train_agent_steps"],
            "test_seconds": test["test_seconds"]}


def _diff(a: Dict[str, Any], b: Dict[str, Any]) -> str:
    b = json.loads(json.dumps(b))
    keys = sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))
    return ", ".join(f"{k}: {a.get(k)!r} -> {b.get(k)!r}" for k in keys)
