"""A finished run's data at the top of its folder, so a committed results folder can be re-analysed.

`rsrl sweep` keeps each group's checkpoints and raw returns in <out>/<group>/ (not committed:
checkpoints are large). What a results folder commits is the top level: table.csv, curves.npz,
timing.json and, written by save_run since issue 34,

    specs.json         every group's GroupSpec (the exact settings of the run)
    test_returns.npz   every agent's test returns [K, L, E], int16 when integral (all of CartPole's
                       and Acrobot's are), so pooled statistics and the authors' plot can be redone

load_run reads a folder back into the groups that claims.py and figures.py take. A folder committed
before these two files existed still loads: its specs are rebuilt from the command in timing.json
under today's presets (checked against its table and curves), its per-seed statistics come from its
table.csv (6 significant digits), and it has no raw test returns, so statistics of pooled returns
are reported as not computable rather than made up. Such a folder also predates selection agents
and per-beta training budgets (its curves.npz has no {group}/role, {group}/episodes): its specs
are rebuilt with selection_seeds 0 and every beta at train_episodes, which is what it ran.
curves.npz holds every training agent (measuring, then selection: {group}/role); a shorter budget's
episodes past its own ({group}/episodes) are read back as NaN.
"""
from __future__ import annotations

import argparse
import csv
import json
import shlex
from pathlib import Path
from typing import Any, Dict, List, Sequence

import numpy as np

SPECS, TEST_RETURNS = "specs.json", "test_returns.npz"
RECONSTRUCTED = ("This folder predates specs.json and test_returns.npz: its settings were rebuilt from the "
                 "command in timing.json under today's presets (a setting the command does not name is today's "
                 "default), its per-seed statistics read from table.csv, and statistics of the pooled test "
                 "returns (pooled CVaR, the authors' plot) cannot be computed from it.")


def _compact(a: np.ndarray) -> np.ndarray:
    integral = a.size and np.all(np.isfinite(a)) and np.all(a == np.round(a)) and np.abs(a).max() < 32767
    return a.astype(np.int16) if integral else a.astype(np.float32)


def save_run(groups: Sequence[Dict[str, Any]], out: Path) -> None:
    """specs.json and test_returns.npz of finished groups (with raw test returns) at the top of out."""
    from .engine import atomic_savez, atomic_write_json

    out = Path(out)
    atomic_write_json(out / SPECS, {g["spec"].name: g["spec"].to_dict() for g in groups})
    arrays = {g["spec"].name: _compact(np.asarray(g["test_returns"])) for g in groups
              if g.get("test_returns") is not None}
    if arrays:
        atomic_savez(out / TEST_RETURNS, **arrays)


def is_committed_folder(out: Path, specs) -> bool:
    """True when out has no per-group folders (a results folder) but has the top-level files."""
    out = Path(out)
    return (not all((out / s.name / "spec.json").is_file() for s in specs)
            and (out / "curves.npz").is_file() and (out / "table.csv").is_file())


def specs_from_command(command: str) -> List[Any]:
    """The GroupSpecs that `command` (an `rsrl sweep ...` line from timing.json) ran, under today's presets."""
    from .engine import group_specs
    from .sweep import add_arguments, build_preset

    argv = shlex.split(command)
    if argv[:2] != ["rsrl", "sweep"]:
        raise ValueError(f"not an rsrl sweep command: {command!r}")
    parser = argparse.ArgumentParser(prog="rsrl sweep")
    add_arguments(parser)
    args = parser.parse_args(argv[2:])
    _, preset = build_preset(args)
    return group_specs(preset, args.env, args.algorithm)


def preset_of(command: str, default: str) -> str:
    """The preset an `rsrl sweep` command line ran (--quick, --preset NAME), else `default`."""
    argv = shlex.split(command or "")
    if "--quick" in argv:
        return "quick"
    for i, a in enumerate(argv):
        if a == "--preset" and i + 1 < len(argv):
            return argv[i + 1]
        if a.startswith("--preset="):
            return a.split("=", 1)[1]
    return default


def _read_specs(out: Path, timing: Dict[str, Any], curves: Dict[str, np.ndarray]):
    import dataclasses

    from .engine import GroupSpec

    if (out / SPECS).is_file():
        return [GroupSpec(**d) for d in json.loads((out / SPECS).read_text()).values()], None
    if "command" not in timing:
        raise ValueError(f"{out}: no {SPECS} and no command in timing.json: cannot tell what was run")
    specs = specs_from_command(timing["command"])
    # what today's presets add and the folder's data says it did not have
    specs = [dataclasses.replace(s, selection_seeds=0) if f"{s.name}/role" not in curves else s for s in specs]
    specs = [dataclasses.replace(s, train_episodes_by_beta={}) if f"{s.name}/episodes" not in curves else s
             for s in specs]
    return specs, RECONSTRUCTED


def _check(spec, agents, train: np.ndarray, z, table_rows: List[Dict[str, str]]) -> None:
    """The rebuilt spec must describe the committed data: agents, episodes, lengths."""
    name = spec.name
    problems = []
    if train.shape != (spec.K_train, spec.max_train_episodes):
        problems.append(f"curves.npz has train returns {train.shape}, the spec {spec.K_train} x {spec.max_train_episodes}")
        raise ValueError(f"{name}: the settings rebuilt for this folder do not match its data: " + "; ".join(problems))
    for key, want in (("beta", [r["beta"] for r in agents]), ("lr", [r["lr"] for r in agents]),
                      ("seed", [r["seed"] for r in agents])):
        got = z.get(f"{name}/{key}")
        if got is not None and not np.allclose(np.asarray(got, float), np.asarray(want, float)):
            problems.append(f"curves.npz's {key} per agent differ from the spec's")
    episodes = z.get(f"{name}/episodes")
    if episodes is not None and not np.array_equal(np.asarray(episodes), spec.budgets()):
        problems.append("curves.npz's episodes per agent differ from the spec's budgets")
    roles = z.get(f"{name}/role")
    if roles is not None and [str(r) for r in roles] != [r["role"] for r in agents]:
        problems.append("curves.npz's role per agent (measuring / selection) differs from the spec's")
    from .claims import row_value

    lengths = sorted({row_value(r) for r in table_rows})
    if lengths != sorted(spec.test_lengths):
        problems.append(f"table.csv has lengths {lengths}, the spec {spec.test_lengths}")
    if table_rows and int(table_rows[0]["n"]) != spec.test_episodes:
        problems.append(f"table.csv has {table_rows[0]['n']} test episodes per length, the spec {spec.test_episodes}")
    if problems:
        raise ValueError(f"{name}: the settings rebuilt for this folder do not match its data: " + "; ".join(problems))


def load_run(out: Path, wanted=None) -> List[Dict[str, Any]]:
    """The groups of a results folder (see the module docstring); `wanted` (GroupSpecs) picks some by name."""
    out = Path(out)
    timing = json.loads((out / "timing.json").read_text()) if (out / "timing.json").is_file() else {}
    with np.load(out / "curves.npz") as z:
        curves = {k: z[k] for k in z.files}
    specs, provenance = _read_specs(out, timing, curves)
    if wanted is not None:
        names = {s.name for s in wanted}
        specs = [s for s in specs if s.name in names] or specs
    with open(out / "table.csv", newline="") as f:
        table = list(csv.DictReader(f))
    raw = dict(np.load(out / TEST_RETURNS)) if (out / TEST_RETURNS).is_file() else {}
    from .claims import row_value

    groups = []
    for spec in specs:
        agents = spec.agents()
        if f"{spec.name}/train_returns" not in curves:
            raise ValueError(f"{out}: curves.npz has no group {spec.name} (has {sorted(curves)})")
        train = curves[f"{spec.name}/train_returns"].astype(float)
        episodes = curves.get(f"{spec.name}/episodes")
        if episodes is not None and episodes.shape == (train.shape[0],):   # past an agent's budget: NaN
            train[np.arange(train.shape[1])[None, :] >= np.asarray(episodes)[:, None]] = np.nan
        rows = [r for r in table if r["env"] == spec.env and r["algorithm"] == spec.algorithm]
        _check(spec, spec.training_agents(), train, curves, rows)
        seed_table = {(int(r["agent"]), row_value(r)): _typed(r) for r in rows}
        test = raw[spec.name].astype(float) if spec.name in raw else None
        g = timing.get("groups", {}).get(spec.name, {})
        groups.append({"spec": spec, "agents": agents, "selection_agents": spec.selection_agents(),
                       "train_returns": train, "test_returns": test,
                       "seed_table": seed_table, "provenance": provenance if test is None else None,
                       "train_seconds": g.get("train_seconds", 0.0), "test_seconds": g.get("test_seconds", 0.0),
                       "train_agent_steps": g.get("train_agent_steps", 0)})
    return groups


def _typed(row: Dict[str, str]) -> Dict[str, Any]:
    """A table.csv row with its numbers as numbers (as claims.tidy_rows writes them)."""
    text = {"env", "algorithm", "parameter"}
    ints = {"seed_index", "seed", "agent", "selected", "n"}
    return {k: (v if k in text or v == "" else int(v) if k in ints else float(v)) for k, v in row.items()}
