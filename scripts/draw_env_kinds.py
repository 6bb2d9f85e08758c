"""Log a few frames of Pendulum and of each MuJoCo task with rsrl_bringup.drawing_continuous
into small .rrd files, to look at them (``../shared/tools/rerun-screenshot X.rrd X.png``).

    .venv/bin/python scripts/draw_env_kinds.py OUT_DIR [--steps 40]

Each recording holds one environment stepped from a seeded reset with a fixed push back and
forth, one frame per step on the ``step`` timeline, and opens at its last frame.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import rerun as rr

REPO = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(REPO / "src" / p) for p in ("rsrl_env_node", "rsrl_common", "rsrl_bringup")]
from rsrl_bringup import drawing_continuous as dc  # noqa: E402
from rsrl_env_node.env_kinds import make_env  # noqa: E402


def push(spec, t):
    low, high = np.array(spec.action_low), np.array(spec.action_high)
    return (low + (high - low) * (0.5 + 0.45 * np.sin(0.35 * t + np.arange(spec.action_size))))[None, :]


def record(kind, out_dir: Path, steps: int, parameters=None) -> Path:
    env = make_env(kind, 1, seed=3, parameters=parameters)
    env.reset()
    name = kind + ("_" + "_".join(f"{k}{v:g}" for k, v in parameters.items()) if parameters else "")
    rec = rr.RecordingStream(f"rsrl_{name}")
    path = out_dir / f"{name}.rrd"
    rec.save(str(path))
    values = env.parameter_values()
    caption = f"{kind}  " + "  ".join(f"{p.name} = {values[p.name][0]:.3g} {p.unit}".rstrip()
                                       for p in env.spec.parameters if p.name in (parameters or {}) or
                                       p.name in ("m", "l", "g", "pole_mass"))
    if kind == "Pendulum":
        dc.log_pendulum_bounds(rec, rr, "/system/env_0")
    else:
        dc.log_mujoco_scene(rec, rr, "/system")
        geoms = dc.geoms_of(env.envs[0].model)
    for t in range(steps):
        action = push(env.spec, t)
        rec.set_time("step", sequence=t)
        if kind == "Pendulum":
            theta = float(env.state[0, 0])
            dc.log_pendulum(rec, rr, "/system/env_0", theta, float(values["l"][0]), float(action[0, 0]),
                            caption=caption)
        else:
            xpos, xquat = env.body_poses(0)
            dc.log_mujoco(rec, rr, "/system/env_0", geoms, xpos, xquat)
        _, _, terminated, truncated = env.step(action)
        if terminated[0] or truncated[0]:
            break
    if kind != "Pendulum":
        rec.log("/system/caption", rr.TextDocument(caption), static=True)
    rec.flush()
    return path


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("out_dir", type=Path)
    ap.add_argument("--steps", type=int, default=40)
    args = ap.parse_args()
    args.out_dir.mkdir(parents=True, exist_ok=True)
    for kind, parameters in [("Pendulum", None), ("Pendulum", {"l": 1.8}), ("InvertedPendulum", None),
                             ("InvertedDoublePendulum", None), ("Hopper", None)]:
        print(record(kind, args.out_dir, args.steps, parameters))


if __name__ == "__main__":
    main()
