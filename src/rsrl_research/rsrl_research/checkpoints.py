"""Resume state of `rsrl sweep` groups: a VectorEnv's arrays and RNG states, atomic files, and the
generation-numbered `Checkpointer` (the core's atomic checkpoint of the agents + an .npz of the
engine/env state, and a small progress.json written last, atomically, naming the generation to
resume from). Restoring gives a bit-identical continuation.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Dict, List, Optional

import numpy as np

from rsrl_common.atomic_file import atomic_write_bytes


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
