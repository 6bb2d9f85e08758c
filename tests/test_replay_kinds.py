"""`rsrl replay` on bags of the continuous kinds (Pendulum, the MuJoCo tasks) and of sweeps of a
parameter other than the pole length (issue 31).

No DDS: the bags are written with the recording core (BagWriter) from rsrl_env_node.env_kinds
driven by seeded actions in Action.action_values, the way the env node, a continuous agent and
the evaluator record them: EnvStep.parameter_names/values, EpisodeSummary.parameter_names/
values, and a RiskReport keyed by parameter_name (RiskRow.pole_length NaN, parameter_value set).
No display: the .rrd files are read back with rerun's chunk reader.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from test_replay import Rrd, run_replay, table_rows

from rsrl_bringup import replay_risk
from rsrl_env_node.env_kinds import make_env
from rsrl_eval_node.bag_reader import read_bag
from rsrl_eval_node.bag_writer import BagWriter
from rsrl_eval_node.risk_metrics import risk_summary

pytest.importorskip("rerun.chunk")


def record_sweep(path, kind, parameter, unit, values, episodes=2, max_steps=12, seed=0, report=True):
    """One env of ``kind`` run ``episodes`` eval episodes at each of ``values`` of ``parameter``
    (set before the episode's reset, as the evaluator's sweep does), with seeded actions."""
    env = make_env(kind, 1, max_episode_steps=max_steps, seed=seed)
    spec = env.spec
    rng = np.random.default_rng(seed)
    names = list(spec.parameter_names)
    t_ns = 1_700_000_000_000_000_000
    rows, episode = [], 0
    with BagWriter(path, metadata={"source": "test_replay_kinds"}) as w:
        for value in values:
            counted = []
            for _ in range(episodes):
                env.set_parameter(parameter, value)
                obs = env.reset()
                in_force = env.parameter_values()
                row = [float(in_force[n][0]) for n in names]
                length = float(in_force["l"][0]) if kind == "Pendulum" else math.nan
                reward, done, total, step = 0.0, (False, False), 0.0, 0
                while True:
                    t_ns += 20_000_000
                    header = {"stamp": {"sec": t_ns // 10**9, "nanosec": t_ns % 10**9}, "frame_id": kind}
                    w.write_env_step({
                        "header": header, "env_id": [0], "episode": [episode], "step": [step],
                        "observation_size": spec.observation_size, "observation": obs[0].astype(float),
                        "reward": [reward], "terminated": [done[0]], "truncated": [done[1]],
                        "pole_length": [length], "parameter_names": names, "parameter_values": row},
                        log_time_ns=t_ns)
                    action = rng.uniform(spec.action_low, spec.action_high)[None, :] * 0.5
                    w.write_action({"header": header, "env_id": [0], "episode": [episode], "step": [step],
                                    "action_values": action[0].astype(np.float32)}, log_time_ns=t_ns + 1)
                    if any(done):
                        w.write_episode_summary({
                            "header": header, "env_id": 0, "episode": episode, "mode": "eval",
                            "episode_return": total, "discounted_return": 0.0, "length": step,
                            "terminated": bool(done[0]), "pole_length": length, "algorithm": "scripted",
                            "beta": -0.5, "training_episodes": 0, "parameter_names": names,
                            "parameter_values": row}, log_time_ns=t_ns + 2)
                        counted.append((episode, total))
                        break
                    obs, r, term, trunc = env.step(action)
                    reward, done, total, step = float(r[0]), (bool(term[0]), bool(trunc[0])), total + float(r[0]), step + 1
                episode += 1
            rows.append(dict(risk_summary([ret for _, ret in counted], (0.1, 0.9)).as_risk_row(math.nan),
                             parameter_value=float(value), counted_env_id=[0] * len(counted),
                             counted_episode=[e for e, _ in counted], counted_run_id=[0] * len(counted)))
        if report:
            w.write_risk_report({"header": {"stamp": {"sec": t_ns // 10**9 + 1, "nanosec": 0}},
                                 "algorithm": "scripted", "beta": -0.5, "alphas": [0.1, 0.9], "rows": rows,
                                 "parameter_name": parameter, "parameter_unit": unit})
    return path, rows


@pytest.fixture(scope="module")
def pendulum_mass(tmp_path_factory):
    d = tmp_path_factory.mktemp("pendulum_mass")
    bag, rows = record_sweep(d / "run.mcap", "Pendulum", "m", "kg", [0.8, 1.2])
    code, out, err = run_replay(bag, "-o", d / "run.rrd")
    assert code == 0, err
    return bag, d / "run.rrd", out, rows


def test_bag_reader_keeps_continuous_actions_and_parameters(pendulum_mass):
    bag, _, _, _ = pendulum_mass
    contents = read_bag(bag)
    assert not contents.problems
    ep = contents.episodes[(0, 0, 2)]
    assert ep.parameters["m"] == 1.2 and ep.parameters["l"] == 1.0
    assert ep.actions == [] and len(ep.action_values) == len(ep.steps) and len(ep.action_values[0]) == 1


def test_mass_sweep_rows_are_keyed_and_labelled_by_the_mass(pendulum_mass):
    bag, rrd_path, out, rows = pendulum_mass
    table = replay_risk.risk_table(read_bag(bag))
    assert (table.parameter, table.unit, table.label) == ("m", "kg", "m [kg]")
    assert sorted(table.counted) == [0.8, 1.2]  # not NaN: the pole length is not the key
    assert table.counted[1.2] == [(0, 0, 2), (0, 0, 3)]
    assert "largest difference 0" in table.check
    rrd = Rrd(rrd_path)
    markdown = rrd.static_value("/risk/table", "TextDocument:text")
    assert "| m [kg] | episodes |" in markdown
    cells = table_rows(markdown)
    assert [c[:3] for c in cells] == [["0.800", "2", f"{rows[0]['mean']:.2f}"],
                                      ["1.200", "2", f"{rows[1]['mean']:.2f}"]]
    assert "m = 0.8 kg" in markdown  # VaR line names the parameter
    assert "2 m [kg] value(s) from the evaluator's RiskReport" in out
    assert "worst counted eval episode at m = 1.2 kg" in out
    # the learning curve: one series per mass, named by it
    assert {"/returns/eval/m_0.800", "/returns/eval/m_1.200"} <= rrd.entities()
    assert rrd.static_value("/returns/eval/m_1.200", "SeriesPoints:names") == "eval m = 1.200 kg"
    assert "/risk/chart" in rrd.entities() and "/risk/distribution" in rrd.entities()


def test_pendulum_is_drawn_upright_at_zero_and_captioned_with_the_mass(pendulum_mass):
    bag, rrd_path, _, _ = pendulum_mass
    rrd = Rrd(rrd_path)
    captions = [r["Points2D:labels"][0] for r in rrd.rows("/system/env_0/caption")]
    assert captions[0] == "episode 0 (eval) · step 0 · m 0.800 kg"
    assert captions[-1].endswith("· m 1.200 kg")
    ep = read_bag(bag).episodes[(0, 0, 1)]
    rod = rrd.rows("/system/env_0/rod", episode=1)
    for row, obs in zip(rod, ep.observations):
        (pivot, tip), = row["LineStrips2D:strips"]
        theta = math.atan2(obs[1], obs[0])
        # gymnasium: theta = 0 up, counter-clockwise; Rerun's 2D y points down
        assert tip == pytest.approx([-math.sin(theta), -math.cos(theta)], abs=1e-6)
        assert pivot == pytest.approx([0.0, 0.0])
    actions = rrd.rows("/plots/env_0/action", episode=1)
    assert [a["Scalars:scalars"][0] for a in actions] == pytest.approx(
        [v[0] for v in ep.action_values[:-1]], abs=1e-6)


def test_sweep_without_a_report_is_recomputed_by_the_varying_parameter(tmp_path):
    bag, rows = record_sweep(tmp_path / "run.mcap", "InvertedPendulum", "pole_mass", "kg", [4.0, 6.0],
                             report=False)
    table = replay_risk.risk_table(read_bag(bag))
    assert (table.source, table.parameter, table.label) == ("recomputed", "pole_mass", "pole_mass [kg]")
    assert [table.value(r) for r in table.rows] == [4.0, 6.0]
    assert [r["mean"] for r in table.rows] == pytest.approx([r["mean"] for r in rows])


@pytest.mark.parametrize("kind, parameter, values", [
    ("InvertedPendulum", "pole_mass", [4.0, 6.0]),
    ("InvertedDoublePendulum", "cart_mass", [8.0]),
    ("Hopper", "friction", [1.0]),
])
def test_mujoco_bodies_are_where_mujoco_puts_them(tmp_path, kind, parameter, values):
    """The replayed geoms sit where MuJoCo put them while the bag was recorded (qpos rebuilt from
    the observation; Hopper's unobserved x integrated), and the caption names the sweep."""
    from rsrl_bringup import drawing_continuous as dc
    from rsrl_common.env_spec import env_spec

    unit = env_spec(kind).parameter(parameter).unit
    bag, _ = record_sweep(tmp_path / "run.mcap", kind, parameter, unit, values, episodes=1, max_steps=8)
    code, out, err = run_replay(bag, "-o", tmp_path / "run.rrd")
    assert code == 0, err
    rrd = Rrd(tmp_path / "run.rrd")
    label = f"{parameter} {values[-1]:.3f}" + (f" {unit}" if unit else "")
    assert rrd.rows("/system/env_0/caption")[-1]["Points3D:labels"][0].endswith(label)
    # redo the recorded run with MuJoCo itself and compare a capsule's place
    env = make_env(kind, 1, max_episode_steps=8, seed=0)
    rng = np.random.default_rng(0)
    env.set_parameter(parameter, values[0])
    env.reset()
    geoms = dc.geoms_of(env.envs[0].model)
    capsule = int(np.flatnonzero(geoms.types == dc.GEOM_CAPSULE)[-1])
    k = int((geoms.types[:capsule] == dc.GEOM_CAPSULE).sum())
    drawn = rrd.rows("/system/env_0/capsules", episode=0)
    for step, row in enumerate(drawn):
        start, length = dc.capsule_ends(geoms, *dc.geom_poses(geoms, *env.body_poses(0)))
        # Hopper's x is not observed: its reset noise (up to 5 mm) and the integration's drift
        tolerance = 1e-4 if kind != "Hopper" else 0.01
        assert row["Capsules3D:translations"][k] == pytest.approx(start[capsule], abs=tolerance), step
        action = rng.uniform(env.spec.action_low, env.spec.action_high)[None, :] * 0.5
        _, _, term, trunc = env.step(action)
        if term[0] or trunc[0]:
            break
    blueprint_views = set(rrd.blueprint_values("ViewBlueprint:class_identifier"))
    assert "3D" in blueprint_views


def test_live_view_draws_pendulum_and_names_the_swept_mass(tmp_path):
    """`rsrl watch` (its LiveView, no DDS): a Pendulum step is drawn right way up, the caption
    and the learning curve name the swept parameter once the evaluator's report says which."""
    import rerun as rr
    import rerun.blueprint as rrb

    from rsrl_bringup.watch import LiveView

    rec = rr.RecordingStream("rsrl_watch_kinds_test")
    rec.save(str(tmp_path / "live.rrd"))
    view = LiveView(rec, rr, rrb)
    report = {"algorithm": "scripted", "beta": 0.0, "alphas": [0.1], "parameter_name": "m",
              "parameter_unit": "kg", "rows": [dict(risk_summary([-200.0, -250.0], (0.1,)).as_risk_row(math.nan),
                                                    parameter_value=0.8, counted_env_id=[0, 0],
                                                    counted_episode=[0, 1])]}
    view.risk_report(report)
    theta = 0.3
    view.offer_step({"frame_id": "Pendulum", "env_id": [0], "episode": [2], "step": [4], "observation_size": 3,
                     "observation": [math.cos(theta), math.sin(theta), 0.0], "reward": [-1.0],
                     "pole_length": [1.0], "parameter_names": ["m", "l", "g"],
                     "parameter_values": [0.8, 1.0, 10.0]}, now_ns=1_000_000_000)
    assert view.draw()
    view.episode({"mode": "eval", "pole_length": 1.0, "episode": 2, "episode_return": -210.0,
                  "parameter_names": ["m", "l", "g"], "parameter_values": [0.8, 1.0, 10.0]}, 2_000_000_000)
    rec.flush()
    rec.disconnect()
    rrd = Rrd(tmp_path / "live.rrd")
    (pivot, tip), = rrd.rows("/system/env_0/rod")[0]["LineStrips2D:strips"]
    assert tip == pytest.approx([-math.sin(theta), -math.cos(theta)], abs=1e-6)
    assert rrd.rows("/system/env_0/caption")[0]["Points2D:labels"] == ["episode 2 · step 4 · m 0.800 kg · live"]
    assert rrd.rows("/returns/eval/m_0.800")[0]["Scalars:scalars"] == [-210.0]
    assert view._colour_fraction("m", 0.8) == pytest.approx(0.5 + math.log2(0.8) / 2)
    assert "| m [kg] |" in rrd.static_value("/risk/table", "TextDocument:text")
