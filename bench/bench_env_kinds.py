"""Step rate of every environment kind in rsrl's vectorised interface (rsrl_env_node.env_kinds)
against gymnasium's own ``step()`` of the same environment, measured side by side in one run.

For each kind: env-steps/s of ``gym.make(<id>)`` (a user's single environment, wrappers included)
and of ``make_env(kind, num_envs)`` at num_envs 1 and 8; random actions drawn up front, episodes
reset as they end (gymnasium: ``reset()``; ours: ``reset(mask=done)``). The three are timed in
alternating short windows and each figure is the median window, so a busy machine slows them alike.
No ROS: this is the environment core the env node steps (item 6 of issue 31 adds the topics).

    .venv/bin/python bench/bench_env_kinds.py [--seconds 0.5] [--repeats 3] [--kinds Pendulum Hopper]
"""
from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(REPO / "src" / "rsrl_env_node"), str(REPO / "src" / "rsrl_common")]
from rsrl_common.env_spec import ALL_ENV_KINDS, env_spec  # noqa: E402
from rsrl_env_node.env_kinds import make_env  # noqa: E402

BLOCK = 256   # calls per timing check


def _action_blocks(spec, num_envs, rng):
    """BLOCK calls' worth of random actions [BLOCK, N(, A)], in the dtype a policy would send."""
    if spec.continuous_actions:
        return rng.uniform(spec.action_low, spec.action_high,
                           size=(BLOCK, num_envs, spec.action_size)).astype(np.float32)
    return rng.integers(0, spec.num_actions, size=(BLOCK, num_envs))


def gym_window(env, actions, seconds):
    """gymnasium's own loop for ``seconds``: returns env-steps/s."""
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        for a in actions:
            _, _, terminated, truncated, _ = env.step(a[0] if a.ndim == 2 else int(a[0]))
            if terminated or truncated:
                env.reset()
        n += len(actions)
    return n / (time.perf_counter() - t0)


def ours_window(env, actions, seconds):
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        for a in actions:
            _, _, terminated, truncated = env.step(a)
            done = terminated | truncated
            if done.any():
                env.reset(mask=done)
        n += len(actions) * env.num_envs
    return n / (time.perf_counter() - t0)


def measure(kind, seconds, repeats):
    spec = env_spec(kind)
    rng = np.random.default_rng(0)
    reference = gym.make(spec.gym_id)
    reference.reset(seed=0)
    ours = {n: make_env(kind, n, seed=0) for n in (1, 8)}
    for env in ours.values():
        env.reset()
    actions = {n: _action_blocks(spec, n, rng) for n in (1, 8)}
    gym_window(reference, actions[1][:32], 0.0)   # warm-up (first calls, env checker)
    for n, env in ours.items():
        ours_window(env, actions[n][:32], 0.0)
    windows = {"gymnasium": [], 1: [], 8: []}
    for _ in range(repeats):
        windows["gymnasium"].append(gym_window(reference, actions[1], seconds))
        for n, env in ours.items():
            windows[n].append(ours_window(env, actions[n], seconds))
    rates = {k: statistics.median(v) for k, v in windows.items()}
    return {"kind": kind, "gym_id": spec.gym_id,
            "gymnasium_steps_per_s": rates["gymnasium"],
            "ours_num_envs_1_steps_per_s": rates[1], "ours_num_envs_8_steps_per_s": rates[8],
            "ratio_num_envs_1": rates[1] / rates["gymnasium"],
            "ratio_num_envs_8": rates[8] / rates["gymnasium"],
            "windows": {str(k): v for k, v in windows.items()}}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--json", default=str(REPO / "bench" / "out" / "env_kinds.json"))
    ap.add_argument("--seconds", type=float, default=0.5, help="seconds per timing window")
    ap.add_argument("--repeats", type=int, default=3, help="windows per configuration (median taken)")
    ap.add_argument("--kinds", nargs="*", default=list(ALL_ENV_KINDS), choices=ALL_ENV_KINDS)
    args = ap.parse_args()
    results = []
    print(f"{'kind':24s} {'gymnasium':>11s} {'ours N=1':>11s} {'ours N=8':>11s}   env-steps/s (ratio to gymnasium)")
    for kind in args.kinds:
        r = measure(kind, args.seconds, args.repeats)
        results.append(r)
        print(f"{kind:24s} {r['gymnasium_steps_per_s']:11.0f} {r['ours_num_envs_1_steps_per_s']:11.0f} "
              f"{r['ours_num_envs_8_steps_per_s']:11.0f}   (N=1 {r['ratio_num_envs_1']:.2f}x, "
              f"N=8 {r['ratio_num_envs_8']:.2f}x)")
    out = {"benchmark": "env_kinds", "python": platform.python_version(), "machine": platform.machine(),
           "numpy": np.__version__, "gymnasium": gym.__version__, "seconds_per_window": args.seconds,
           "repeats": args.repeats, "results": results}
    path = Path(args.json)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=2))
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
