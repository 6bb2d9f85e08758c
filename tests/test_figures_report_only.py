"""`rsrl sweep --report-only` on a results folder as it is committed (no per-group folders), and the
figures of the report. One tiny real sweep (CartPole R-REINFORCE, 2 seeds), then its top-level files
alone. Pure in-process (no DDS); about 15 s on 2 cores."""
from __future__ import annotations

import argparse
import json
import shutil

import numpy as np
import pytest
import torch

from rsrl_research import claims, figures, run_data, sweep

torch.set_num_threads(1)
TOP_LEVEL = ("table.csv", "curves.npz", "timing.json", "specs.json", "test_returns.npz")


def run_cli(argv):
    parser = argparse.ArgumentParser()
    sweep.add_arguments(parser)
    return sweep.main(parser.parse_args(argv))


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory):
    base = tmp_path_factory.mktemp("report_only")
    cfg = base / "cfg.json"
    cfg.write_text('{"seeds": 3, "train_episodes": 12, "test_episodes": 10, "selection_window": 5, '
                   '"moving_average": 5, "checkpoint_every": 4}')
    argv = ["--quick", "--config", str(cfg), "--algorithm", "r_reinforce", "--out", str(base / "run"),
            "--progress-period", "0"]
    assert run_cli(argv) == 0
    timing = json.loads((base / "run" / "timing.json").read_text())
    timing["command"] = "rsrl sweep " + " ".join(argv)        # what the CLI records (pytest's argv is not it)
    (base / "run" / "timing.json").write_text(json.dumps(timing))
    return base


def committed_copy(base, name, keep=TOP_LEVEL):
    """The run's folder as results/ commits it: top-level files only, under the same folder name."""
    dst = base / name / "run"
    dst.mkdir(parents=True)
    for f in keep:
        shutil.copy(base / "run" / f, dst / f)
    return dst


def test_a_committed_folder_regenerates_the_same_report(finished_run):
    # the report the sweep wrote from its per-group folders; past its header (the command line, which
    # under pytest is pytest's) every line must come back from the committed files alone
    original = (finished_run / "run" / "report.md").read_text().split("## Learning-rate selection")[1]
    assert "## The authors' plot, as the authors' plot computes it" in original
    with np.load(finished_run / "run" / "test_returns.npz") as z:
        assert z["cartpole_r_reinforce"].dtype == np.int16 and z["cartpole_r_reinforce"].shape == (18, 7, 10)
    # a results folder: no per-group folders, only what is committed; same report, same table
    folder = committed_copy(finished_run, "committed")
    assert run_cli(["--report-only", "--out", str(folder)]) == 0
    assert (folder / "report.md").read_text().split("## Learning-rate selection")[1] == original
    assert (folder / "table.csv").read_text() == (finished_run / "run" / "table.csv").read_text()
    kinds = sorted(p.name.split("cartpole_r_reinforce_")[1] for p in (folder / "figures").glob("*.png"))
    assert kinds == ["bb.png", "cc.png", "ll.png", "ll_authors.png", "tt.png"]


def test_a_folder_from_before_specs_and_test_returns_still_regenerates(finished_run):
    """Specs from the command in timing.json, per-seed statistics from table.csv, pooled ones n/a."""
    folder = committed_copy(finished_run, "old", keep=("table.csv", "curves.npz", "timing.json"))
    full = run_data.load_run(committed_copy(finished_run, "full"))
    assert run_cli(["--report-only", "--out", str(folder)]) == 0
    report = (folder / "report.md").read_text()
    assert run_data.RECONSTRUCTED in report
    assert "not computable from this folder's data" in report
    assert not (folder / "specs.json").exists() and not (folder / "test_returns.npz").exists()
    old, = run_data.load_run(folder)
    assert old["test_returns"] is None and old["spec"] == full[0]["spec"]
    # the seed-mean statistics agree with those of the raw returns (the table keeps 6 digits)
    for a, b in zip(claims.claim_robustness(old)["rows"], claims.claim_robustness(full[0])["rows"]):
        assert a["diff"]["estimate"] == pytest.approx(b["diff"]["estimate"], abs=1e-3)
        assert a["pooled_diff"] is None and b["pooled_diff"] is not None
    kinds = sorted(p.name.split("cartpole_r_reinforce_")[1] for p in (folder / "figures").glob("*.png"))
    assert kinds == ["bb.png", "cc.png", "ll.png", "tt.png"]
    assert np.all(np.isnan(figures.ll_data(old)[0.0]["cvar_0.1"]))          # no pooled line without raw returns


def test_an_old_folder_keeps_its_data_and_regenerates_twice(finished_run):
    """A folder from before selection agents (curves.npz without role / episodes): --report-only
    rewrites its report only, so running it again reads the same data the same way."""
    folder = committed_copy(finished_run, "older", keep=("table.csv", "curves.npz", "timing.json"))
    with np.load(folder / "curves.npz") as z:   # measuring agents first, then the selection agents
        measuring = int((z["cartpole_r_reinforce/role"] == "measure").sum())
        kept = {k: z[k][:measuring] for k in z.files if not k.endswith(("/role", "/episodes"))}
    np.savez_compressed(folder / "curves.npz", **kept)
    data = {f: (folder / f).read_bytes() for f in ("table.csv", "curves.npz")}
    assert run_cli(["--report-only", "--out", str(folder)]) == 0
    first = (folder / "report.md").read_text()
    assert {f: (folder / f).read_bytes() for f in data} == data
    assert run_cli(["--report-only", "--out", str(folder)]) == 0
    assert (folder / "report.md").read_text() == first


def test_a_folder_whose_data_does_not_match_its_command_is_refused(finished_run, capsys):
    folder = committed_copy(finished_run, "mismatch", keep=("table.csv", "curves.npz", "timing.json"))
    timing = json.loads((folder / "timing.json").read_text())
    timing["command"] = timing["command"].replace("--quick", "--quick --seeds 5")
    (folder / "timing.json").write_text(json.dumps(timing))
    assert run_cli(["--report-only", "--out", str(folder)]) == 2
    assert "do not match its data" in capsys.readouterr().err
    assert not (folder / "report.md").exists()
