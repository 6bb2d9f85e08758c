"""report.py: JSON / CSV / Markdown of a known summary (values worked out by hand), atomic writes.

Pure Python, no ROS; runs in well under a second.
"""
import csv
import io
import json
import math
import os

import pytest

from rsrl_common.atomic_file import atomic_write_text
from rsrl_eval_node import report as reports
from rsrl_eval_node.sweep_plan import COUNTED, LEVEL_DONE, NOT_COUNTED, SWEEP_DONE, ReturnTally, SweepPlan

# Pole length 0.3: returns 10, 20, 30, 40 (n 4). mean 25; std sqrt(500/3) = 12.9099...
#   VaR_0.1 = x_(ceil 0.4 = 1) = 10, VaR_0.9 = x_(ceil 3.6 = 4) = 40
#   CVaR_0.1 = 10 * 0.4 / 0.4 = 10; CVaR_0.9 = (10 + 20 + 30 + 40 * 0.6) / 3.6 = 84 / 3.6 = 23.333...
#   mean(R <= VaR): 10 and (10+20+30+40)/4 = 25
# Pole length 0.5: returns 200, 50, 200, 200, 200 (n 5; four tie at the cap). mean 170;
#   std sqrt((120^2 + 4 * 30^2) / 4) = sqrt(4500) = 67.0820...
#   VaR_0.1 = x_(1) = 50, VaR_0.9 = x_(5) = 200
#   CVaR_0.1 = 50; CVaR_0.9 = (50 + 3 * 200 + 200 * 0.5) / 4.5 = 750 / 4.5 = 166.666...
#   mean(R <= 200) = 170: the paper's estimator gives the tied atom its full weight.
RETURNS = {0.5: [200.0, 50.0, 200.0, 200.0, 200.0], 0.3: [10.0, 20.0, 30.0, 40.0]}
EPISODES = {0.5: [(0, 5), (0, 6), (0, 7), (1, 2), (1, 3)], 0.3: [(0, 1), (0, 2), (1, 0), (1, 1)]}
STD_03 = math.sqrt(500 / 3)
STD_05 = math.sqrt(4500)


@pytest.fixture
def known():
    return reports.build_report(RETURNS, (0.1, 0.9), algorithm="r_reinforce", beta=-0.01,
                                episodes_by_length=EPISODES, info={"bag": "bags/x.mcap"})


def test_json_has_one_row_per_length_with_hand_computed_metrics(known):
    data = json.loads(reports.to_json(known))
    assert data["algorithm"] == "r_reinforce" and data["beta"] == -0.01
    assert data["alphas"] == [0.1, 0.9]
    assert data["num_episodes"] == 9
    assert data["bag"] == "bags/x.mcap"
    first, second = data["rows"]
    assert first["pole_length"] == 0.3 and first["num_episodes"] == 4
    assert first["mean"] == pytest.approx(25.0) and first["std"] == pytest.approx(STD_03)
    assert first["value_at_risk"] == [10.0, 40.0]
    assert first["cvar"] == pytest.approx([10.0, 84 / 3.6])
    assert first["cvar_conditional_mean"] == pytest.approx([10.0, 25.0])
    assert first["episodes"] == [[0, 1], [0, 2], [1, 0], [1, 1]]
    assert second["pole_length"] == 0.5 and second["num_episodes"] == 5
    assert second["mean"] == pytest.approx(170.0) and second["std"] == pytest.approx(STD_05)
    assert second["value_at_risk"] == [50.0, 200.0]
    assert second["cvar"] == pytest.approx([50.0, 750 / 4.5])
    assert second["cvar_conditional_mean"] == pytest.approx([50.0, 170.0])
    assert second["episodes"] == [[0, 5], [0, 6], [0, 7], [1, 2], [1, 3]]


def test_risk_report_fields_match_the_message_layout(known):
    fields = reports.risk_report_fields(known)
    assert set(fields) == {"algorithm", "beta", "alphas", "rows"}
    assert set(fields["rows"][0]) == {"pole_length", "num_episodes", "mean", "std",
                                      "value_at_risk", "cvar", "cvar_conditional_mean"}


def test_csv_rows_at_full_precision(known):
    rows = list(csv.reader(io.StringIO(reports.to_csv(known))))
    assert rows[0] == ["algorithm", "beta", "pole_length", "num_episodes", "mean", "std",
                       "var_0.1", "var_0.9", "cvar_0.1", "cvar_0.9",
                       "cvar_conditional_mean_0.1", "cvar_conditional_mean_0.9"]
    assert len(rows) == 3
    a, b = rows[1], rows[2]
    assert a[:4] == ["r_reinforce", "-0.01", "0.3", "4"]
    assert [float(v) for v in a[4:]] == pytest.approx(
        [25.0, STD_03, 10.0, 40.0, 10.0, 84 / 3.6, 10.0, 25.0], rel=1e-15)
    assert b[:4] == ["r_reinforce", "-0.01", "0.5", "5"]
    assert [float(v) for v in b[4:]] == pytest.approx(
        [170.0, STD_05, 50.0, 200.0, 50.0, 750 / 4.5, 50.0, 170.0], rel=1e-15)


def test_markdown_table_lines_up():
    expected = (
        "Evaluation returns by pole length: 9 episodes, algorithm r_reinforce, beta -0.01\n"
        "\n"
        "| pole length | n |   mean |   std | VaR_0.1 | VaR_0.9 | CVaR_0.1 | CVaR_0.9 "
        "| mean(R<=VaR_0.1) | mean(R<=VaR_0.9) |\n"
        "|------------:|--:|-------:|------:|--------:|--------:|---------:|---------:"
        "|-----------------:|-----------------:|\n"
        "|         0.3 | 4 |  25.00 | 12.91 |   10.00 |   40.00 |    10.00 |    23.33 "
        "|            10.00 |            25.00 |\n"
        "|         0.5 | 5 | 170.00 | 67.08 |   50.00 |  200.00 |    50.00 |   166.67 "
        "|            50.00 |           170.00 |\n"
        "\n" + reports.MARKDOWN_NOTE + "\n")
    known = reports.build_report(RETURNS, (0.1, 0.9), algorithm="r_reinforce", beta=-0.01)
    assert reports.to_markdown(known) == expected


def test_empty_report_says_so():
    empty = reports.build_report({}, (0.1, 0.9))
    assert "(no evaluation episodes yet)" in reports.to_markdown(empty)
    assert json.loads(reports.to_json(empty))["rows"] == []
    assert reports.to_csv(empty).count("\n") == 1


def test_report_files_beside_the_bag(known, tmp_path):
    bag = tmp_path / "rsrl_20250101-120000_000000.mcap"
    paths = reports.write_report_files(known, bag)
    assert {k: p.name for k, p in paths.items()} == {
        "json": "rsrl_20250101-120000_000000.json", "csv": "rsrl_20250101-120000_000000.csv",
        "md": "rsrl_20250101-120000_000000.md"}
    assert json.loads(paths["json"].read_text())["num_episodes"] == 9
    assert paths["md"].read_text() == reports.to_markdown(known)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(p.name for p in paths.values())


def test_each_sweep_gets_files_of_its_own_beside_the_cumulative_ones(known, tmp_path):
    bag = tmp_path / "rsrl_20250101-120000_000000.mcap"
    first = reports.write_report_files(known, bag, "sweep-1")
    second = reports.write_report_files(reports.build_report({0.5: [1.0]}), bag, "sweep-2")
    cumulative = reports.write_report_files(known, bag)
    assert first["json"].name == "rsrl_20250101-120000_000000.sweep-1.json"
    assert second["md"].name == "rsrl_20250101-120000_000000.sweep-2.md"
    assert json.loads(first["json"].read_text())["num_episodes"] == 9      # not overwritten
    assert json.loads(second["json"].read_text())["num_episodes"] == 1
    assert len({p for paths in (first, second, cumulative) for p in paths.values()}) == 9
    for bad in ("", "../x", ".hidden", "a/b"):
        with pytest.raises(ValueError, match="plain name"):
            reports.report_paths(bag, bad)


@pytest.mark.parametrize("umask", [0o022, 0o077, 0o002])
def test_report_files_follow_the_umask_like_a_plain_open(known, tmp_path, umask):
    old = os.umask(umask)
    try:
        plain = tmp_path / "plain.mcap"
        open(plain, "xb").close()              # how BagWriter creates the bag
        paths = reports.write_report_files(known, plain)
    finally:
        os.umask(old)
    assert (plain.stat().st_mode & 0o777) == 0o666 & ~umask
    for path in paths.values():
        assert (path.stat().st_mode & 0o777) == 0o666 & ~umask, path


def test_atomic_write_replaces_whole_file_and_keeps_old_one_on_failure(tmp_path, monkeypatch):
    # the write every report file goes through (rsrl_common.atomic_file)
    target = tmp_path / "report.json"
    atomic_write_text(target, "old content that is longer\n")
    inode = target.stat().st_ino
    atomic_write_text(target, "new\n")
    assert target.read_text() == "new\n"
    assert target.stat().st_ino != inode  # a new file renamed over the old, not rewritten

    def broken_fsync(fd):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "fsync", broken_fsync)
    with pytest.raises(OSError, match="No space"):
        atomic_write_text(target, "half written")
    assert target.read_text() == "new\n"
    assert [p.name for p in tmp_path.iterdir()] == ["report.json"]  # no temp file left


def test_invalid_returns_are_refused_with_a_reason():
    with pytest.raises(ValueError, match="NaN"):
        reports.build_report({0.5: [1.0, float("nan")]})
    with pytest.raises(ValueError, match="finite"):
        ReturnTally().add(0.5, float("inf"))


def test_sweep_plan_counts_only_episodes_that_ran_with_the_current_length():
    plan = SweepPlan([0.3, 0.5], episodes_per_length=2)
    assert plan.current_length == 0.3
    assert plan.count(0.3, 10.0, (0, 0)) == NOT_COUNTED  # finished before the length was sent
    plan.length_requested()
    assert plan.count(0.5, 11.0, (0, 1)) == NOT_COUNTED  # still the old length
    assert plan.count(0.3, 12.0, (0, 2)) == COUNTED
    assert plan.count(0.30000000000000004, 13.0, (0, 3)) == LEVEL_DONE
    assert plan.current_length == 0.5 and not plan.requested
    assert plan.count(0.5, 14.0, (0, 4)) == NOT_COUNTED  # level 2 not requested yet
    plan.length_requested()
    assert plan.count(0.3, 15.0, (0, 5)) == NOT_COUNTED  # in flight with the old length
    assert plan.count(0.5, 16.0, (0, 6)) == COUNTED
    assert plan.count(0.5, 17.0, (0, 7)) == SWEEP_DONE
    assert plan.finished and plan.status == "done" and plan.current_length is None
    assert plan.count(0.5, 18.0, (0, 8)) == NOT_COUNTED
    assert plan.tally.returns_by_length() == {0.3: [12.0, 13.0], 0.5: [16.0, 17.0]}
    assert plan.tally.episodes_by_length() == {0.3: [(0, 2), (0, 3)], 0.5: [(0, 6), (0, 7)]}


def test_sweep_plan_refuses_bad_lengths_and_records_failure():
    for lengths, match in (([], "at least one"), ([0.3, 0.3], "twice"), ([-0.1], "positive"),
                           ([float("nan")], "finite")):
        with pytest.raises(ValueError, match=match):
            SweepPlan(lengths, 1)
    with pytest.raises(ValueError, match=">= 1"):
        SweepPlan([0.3], 0)
    plan = SweepPlan([0.3], 1)
    plan.fail("the env node refused pole_length 0.3 m: out of range")
    assert plan.failed and not plan.running and plan.status == "failed"
    assert "refused" in plan.progress()
    assert plan.as_dict()["error"].startswith("the env node refused")
