"""Checkpoints: a plain dict of tensors + plain hyperparameters, written atomically, read safely.

save() writes to a temporary file in the same directory, flushes, fsyncs and os.replace()s it
over the target, so a crash leaves either the old or the new checkpoint, never a torn one.
load() uses torch.load(weights_only=True) only (no pickled code is ever executed) and restores
everything a bit-identical continuation needs: weights, Adam moments and steps, RNG counters,
the in-progress episode (buffers, pending observation), counters.
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import Optional, Union

import torch

from rsrl_common.atomic_file import atomic_write

from .agents import FORMAT, make_agents, parameters_of

PathLike = Union[str, os.PathLike]
SUFFIX = ".pt"


class CheckpointError(RuntimeError):
    """The file is not a readable rsrl agents checkpoint (truncated, corrupt or foreign)."""


def state_of(agents) -> dict:
    """The agents' full state: tensors, lists and plain numbers only (weights_only-loadable)."""
    return agents.state_dict()


def agents_from_state(sd: dict):
    if not isinstance(sd, dict) or sd.get("format") != FORMAT:
        raise CheckpointError(f"not an rsrl agents checkpoint (format {sd.get('format') if isinstance(sd, dict) else type(sd)!r}, expected {FORMAT!r})")
    h = dict(sd["hyper"])
    # only the parameters this algorithm uses (older checkpoints list lr_critic, weight_form, ...
    # for every algorithm, and make_agents refuses a parameter that would do nothing)
    used = parameters_of(h["algorithm"], h.get("variant"))
    options = {key: h[key] for key in used if key in h}
    if "variant" in used:
        options["variant"] = h.get("variant", "paper")
    agents = make_agents(h["algorithm"], h["obs_size"], h["num_actions"], h["hidden"], beta=h["beta"],
                         gamma=h["gamma"], lr_actor=h["lr_actor"], seed=h["seed"], num_agents=h["num_agents"],
                         lr_decay_episodes=h.get("lr_decay_episodes", 0.0), action_low=h.get("action_low"),
                         action_high=h.get("action_high"), **options)
    agents.load_state_dict(sd)
    return agents


def save(agents, path: PathLike) -> Path:
    """Atomically write the agents' full state to path (tmp + flush + fsync + os.replace)."""
    return atomic_write(path, lambda f: torch.save(state_of(agents), f))


def load(path: PathLike):
    """Agents restored from a checkpoint written by save(); raises CheckpointError if unreadable."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"checkpoint {path} does not exist")
    try:
        sd = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # truncated zip, bad pickle, disallowed global, ...
        raise CheckpointError(f"checkpoint {path} is truncated or corrupt: {type(e).__name__}: {e}") from e
    try:
        return agents_from_state(sd)
    except CheckpointError:
        raise
    except Exception as e:
        raise CheckpointError(f"checkpoint {path} has an unexpected layout: {type(e).__name__}: {e}") from e


def latest_checkpoint(directory: PathLike) -> Optional[Path]:
    """The most recently written *.pt file in directory (None if there is none).

    Ordered by modification time, then name; temporary files of an interrupted save are ignored.
    """
    d = Path(directory)
    if not d.is_dir():
        return None
    files = [p for p in d.iterdir() if p.is_file() and p.suffix == SUFFIX and not p.name.startswith(".")]
    if not files:
        return None
    return max(files, key=lambda p: (p.stat().st_mtime_ns, p.name))
