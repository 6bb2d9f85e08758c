"""`rsrl sweep` on continuous control (preset continuous): groups keyed by a named physical parameter
(GroupSpec.sweep_parameter), Gaussian policies trained on env_kinds.make_env and tested at each value.

Tiny and in-process (no DDS): 2 seeds x 3 betas, 3 training episodes of at most 50 steps, 2 test
values, 3 test episodes; about 30 s on 2 cores."""
from __future__ import annotations

import argparse
import csv
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from rsrl_research import claims, engine, run_data, sweep
from rsrl_research.group_spec import make_parameter_env

torch.set_num_threads(1)
REPO = Path(__file__).resolve().parents[1]
TOP_LEVEL = ("table.csv", "curves.npz", "timing.json", "specs.json", "test_returns.npz")
TINY = ["--preset", "continuous", "--seeds", "2", "--train-episodes", "3", "--test-episodes", "3",
        "--max-episode-steps", "50", "--progress-period", "0"]


def run_cli(argv):
    parser = argparse.ArgumentParser()
    sweep.add_arguments(parser)
    return sweep.main(parser.parse_args(argv))


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory):
    """InvertedPendulum R-AC over pole_mass 2.5 and 20 kg, Pendulum R-REINFORCE over g 5 and 15 m/s^2."""
    base = tmp_path_factory.mktemp("continuous")
    runs = {}
    for env, alg, parameter, values in (("InvertedPendulum", "r_ac", "pole_mass", ["2.5", "20"]),
                                        ("Pendulum", "r_reinforce", "g", ["5", "10", "15"])):
        out = base / env
        argv = TINY + ["--env", env, "--algorithm", alg, "--sweep-parameter", parameter, "--test-values", *values,
                       "--out", str(out)]
        if env == "InvertedPendulum":
            argv += ["--nominal-value", "2.5"]
        assert run_cli(argv) == 0
        timing = json.loads((out / "timing.json").read_text())
        timing["command"] = "rsrl sweep " + " ".join(argv)     # what the CLI records (pytest's argv is not it)
        (out / "timing.json").write_text(json.dumps(timing))
        runs[env] = (out, argv)
    return runs


def test_a_continuous_group_trains_and_tests_at_each_value(finished_run):
    out, _ = finished_run["InvertedPendulum"]
    g = claims.load_group(out / "invertedpendulum_r_ac")
    spec = g["spec"]
    assert spec.continuous and spec.sweep_parameter == "pole_mass" and spec.test_values == [2.5, 20.0]
    assert spec.nominal_value == 2.5 and spec.max_episode_steps == 50
    assert g["train_returns"].shape == (6, 3) and np.isfinite(g["train_returns"]).all()
    test = g["test_returns"]
    assert test.shape == (6, 2, 3) and np.isfinite(test).all()
    assert (test > 0).all() and (test <= 50).all()     # +1 per step alive, capped at 50 steps
    pendulum, _ = finished_run["Pendulum"]
    p = claims.load_group(pendulum / "pendulum_r_reinforce")
    assert p["test_returns"].shape == (6, 3, 3) and (p["test_returns"] < 0).all()
    # the frozen policies are the same at each value: the returns differ because the physics does
    assert not np.allclose(p["test_returns"][:, 0], p["test_returns"][:, 2])


def test_the_parameter_changes_the_physics():
    spec = engine.group_specs(sweep.build_preset(_args(TINY + ["--env", "InvertedPendulum"]))[1])[0]
    assert spec.sweep_parameter == "pole_mass"
    light, heavy = make_parameter_env(spec, 1, 2.5), make_parameter_env(spec, 1, 20.0)
    light.reset(seed=3)
    heavy.reset(seed=3)
    assert light.model_values()["pole_mass"] == pytest.approx(2.5)
    assert heavy.model_values()["pole_mass"] == pytest.approx(20.0)
    push = np.full((1, 1), 3.0, dtype=np.float32)
    for _ in range(5):
        a, b = light.step(push)[0], heavy.step(push)[0]
    assert not np.allclose(a, b)        # the same pushes move a heavier pole differently


def test_report_table_and_figures_name_the_parameter_with_its_unit(finished_run):
    out, _ = finished_run["InvertedPendulum"]
    with open(out / "table.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0])[-2:] == ["parameter", "value"]
    assert {r["parameter"] for r in rows} == {"pole_mass"} and {r["value"] for r in rows} == {"2.5", "20"}
    assert {r["pole_length"] for r in rows} == {""}
    report = (out / "report.md").read_text()
    assert "swept: pole_mass [kg] = 2.5, 20" in report
    assert "pole_mass = 2.5 kg" in report and "pole_mass = 20 kg" in report    # claim 1 items
    assert "Does not apply" in report                                          # claim 2: Acrobot only
    assert "Threshold 950 on the 100-episode moving average" in report         # claim 3, per env
    kinds = sorted(p.name.split("invertedpendulum_r_ac_")[1] for p in (out / "figures").glob("*r_ac*.png"))
    assert kinds == ["bb.png", "cc.png", "ll.png", "ll_authors.png", "tt.png"]
    spec = claims.load_group(out / "invertedpendulum_r_ac")["spec"]
    assert spec.parameter_label() == "pole_mass [kg]"
    pendulum, _ = finished_run["Pendulum"]
    assert "Threshold -250 on the 100-episode moving average" in (pendulum / "report.md").read_text()
    assert "swept: g [m/s^2] = 5, 10, 15" in (pendulum / "report.md").read_text()


def test_report_only_reloads_a_continuous_run_and_its_committed_copy(finished_run, tmp_path):
    out, argv = finished_run["InvertedPendulum"]
    table = (out / "table.csv").read_text()
    original = (out / "report.md").read_text().split("## Learning-rate selection")[1]
    assert run_cli(argv + ["--report-only"]) == 0
    assert (out / "table.csv").read_text() == table
    # a results folder: top-level files only
    folder = tmp_path / out.name
    folder.mkdir()
    for f in TOP_LEVEL:
        shutil.copy(out / f, folder / f)
    assert run_data.is_committed_folder(folder, engine.group_specs(sweep.build_preset(_args(argv))[1], None,
                                                                   ["r_ac"]))
    argv_copy = [a if a != str(out) else str(folder) for a in argv]
    assert run_cli(argv_copy + ["--report-only"]) == 0
    assert (folder / "table.csv").read_text() == table
    assert (folder / "report.md").read_text().split("## Learning-rate selection")[1] == original
    group, = run_data.load_run(folder)
    assert group["spec"].sweep_parameter == "pole_mass" and group["test_returns"].shape == (6, 2, 3)


def test_an_old_committed_length_folder_still_loads(tmp_path):
    src = REPO / "results" / "cartpole_r_ac"
    folder = tmp_path / src.name
    folder.mkdir()
    for f in ("table.csv", "curves.npz", "timing.json", "specs.json", "test_returns.npz"):
        if (src / f).is_file():
            shutil.copy(src / f, folder / f)
    group, = run_data.load_run(folder)
    assert group["spec"].sweep_parameter == "pole_length" and not group["spec"].continuous
    table = (folder / "table.csv").read_text()
    assert run_cli(["--report-only", "--env", "CartPole", "--algorithm", "r_ac", "--out", str(folder)]) == 0
    assert (folder / "table.csv").read_text() == table        # the same columns and numbers as committed
    assert "l = 0.2" in (folder / "report.md").read_text()


def test_bad_parameters_are_refused(capsys):
    assert run_cli(TINY + ["--env", "InvertedPendulum", "--sweep-parameter", "pole_length",
                           "--test-values", "0.5", "--out", "/nonexistent/x"]) == 2
    assert "no physical parameter 'pole_length'" in capsys.readouterr().err
    assert run_cli(TINY + ["--env", "CartPole", "--preset", "paper", "--sweep-parameter", "masspole",
                           "--test-values", "0.1", "--out", "/nonexistent/x"]) == 2
    assert "only the pole length" in capsys.readouterr().err


def test_an_unfinished_continuous_training_is_refused(tmp_path):
    spec = engine.group_specs(sweep.build_preset(_args(TINY + ["--env", "Pendulum"]))[1], None, ["r_ac"])[0]
    ckpt = engine.Checkpointer(tmp_path)
    tmp_path.mkdir(exist_ok=True)
    ckpt.write({"phase": "train", "group": spec.name})
    with pytest.raises(RuntimeError, match="cannot resume"):
        engine.train_group(spec, ckpt)
    with pytest.raises(engine.Interrupted, match="not resumable"):
        engine.train_group(spec, engine.Checkpointer(tmp_path / "fresh"), stop=lambda: True)


def _args(argv):
    parser = argparse.ArgumentParser()
    sweep.add_arguments(parser)
    return parser.parse_args(argv)


def test_an_agents_test_returns_do_not_depend_on_its_batch(finished_run):
    from rsrl_agent_node.algorithms import load

    out, _ = finished_run["Pendulum"]
    g = claims.load_group(out / "pendulum_r_reinforce")
    agents = load(out / "pendulum_r_reinforce" / "trained.pt")
    agents.train = False
    seeds = [r["seed"] for r in g["agents"]]
    one_per_chunk = engine._continuous_evaluation_returns(agents, g["spec"], seeds, 2, max_envs=3)
    assert np.array_equal(one_per_chunk, g["test_returns"][:, 2])


def test_agents_from_tests_the_same_agents_over_another_parameter(finished_run, tmp_path, capsys):
    """The pole-mass run's agents (trained at pole_mass 2.5 kg) tested over gravity without training
    again: the same training returns, pole_mass held at 2.5 in every test env, the report says so."""
    source, _ = finished_run["InvertedPendulum"]
    out = tmp_path / "gravity"
    argv = TINY + ["--env", "InvertedPendulum", "--algorithm", "r_ac", "--sweep-parameter", "gravity",
                   "--test-values", "9.81", "19.6", "--out", str(out), "--agents-from", str(source)]
    assert run_cli(argv) == 0
    err = capsys.readouterr().err
    assert "testing the agents trained in" in err and "invertedpendulum_r_ac train]" not in err   # no training
    progress = json.loads((out / "invertedpendulum_r_ac" / "progress.json").read_text())
    assert progress["phase"] == "done" and progress["agents_from"] == str(source / "invertedpendulum_r_ac")
    g = claims.load_group(out / "invertedpendulum_r_ac")
    trained = claims.load_group(source / "invertedpendulum_r_ac")
    spec = g["spec"]
    assert spec.sweep_parameter == "gravity" and spec.test_values == [9.81, 19.6]
    assert spec.held_parameters == {"pole_mass": 2.5}
    np.testing.assert_array_equal(g["train_returns"], trained["train_returns"])
    assert g["test_returns"].shape == (6, 2, 3) and np.isfinite(g["test_returns"]).all()
    env = make_parameter_env(spec, 1, 19.6)
    env.reset(seed=0)
    assert env.model_values()["pole_mass"] == pytest.approx(2.5)
    assert env.model_values()["gravity"] == pytest.approx(19.6)
    assert "held here at their training pole_mass = 2.5" in (out / "report.md").read_text()
    # other agents than the source trained: refused, with what differs
    other = [a if a != "2" else "3" for a in argv[:-4]] + ["--out", str(tmp_path / "other"), "--agents-from", str(source)]
    assert run_cli(other) == 2
    assert "trained other agents than this command describes: seeds 2 there, 3 here" in capsys.readouterr().err
