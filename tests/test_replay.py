"""`rsrl replay`: bags from a real env-core run -> Rerun recordings, read back with rerun's reader.

No DDS: the bags are written with the recording core (BagWriter) from rsrl_env_node.vector_env
driven by random actions, the way the env node and agent talk in lockstep (next-step autoreset:
the last step of an episode is answered too, then the env shows step 0 of episode + 1).
The .rrd files are read back with rerun 0.41's chunk reader (rerun.chunk.RrdReader; 0.41 has no
rerun.dataframe module, and its ChunkStore.reader() needs datafusion, which is not installed).
Runtime: about 10 s.
"""
from __future__ import annotations

import argparse
import contextlib
import io
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest

from rsrl_bringup import drawing, replay, replay_episodes
from rsrl_env_node.vector_env import make_vector_env
from rsrl_eval_node.bag_reader import read_bag
from rsrl_eval_node.bag_writer import BagWriter
from rsrl_eval_node.risk_metrics import risk_summary

rr_chunk = pytest.importorskip("rerun.chunk")

REPO = Path(__file__).resolve().parents[1]
SRC_PATHS = [str(REPO / "src" / p) for p in ("rsrl_bringup", "rsrl_eval_node", "rsrl_env_node")]

# gymnasium's CartPole renderer, in its own numbers: 600 px for 4.8 m, cart 30 px high, the axle a
# quarter of that above the cart's centre.
GYM_SCALE = 600 / 4.8
GYM_AXLE = 30 / 4 / GYM_SCALE


# ----------------------------------------------------------------------------- recording a run
def record_run(path, kind, phases, num_envs=1, seed=0, risk_report=True, max_episode_steps=200,
               chunk_size=1024 * 1024):
    """Run the env core with random actions and record it like the evaluator does.

    ``phases``: [(mode, pole length, episodes per env)]. Returns the bag path.
    """
    env = make_vector_env(kind, num_envs, max_episode_steps, phases[0][1], seed=seed)
    rng = np.random.default_rng(seed)
    plan = [(mode, length) for mode, length, k in phases for _ in range(k)]
    n = num_envs
    done_count = np.zeros(n, dtype=int)
    obs = env.reset(seed=seed).astype(np.float64)
    steps, eps = np.zeros(n, dtype=int), np.zeros(n, dtype=int)
    rew, ret = np.zeros(n), np.zeros(n)
    term, trunc = np.zeros(n, bool), np.zeros(n, bool)
    active = np.ones(n, bool)
    t_ns = 1_700_000_000_000_000_000
    with BagWriter(path, metadata={"source": "test_replay"}, chunk_size=chunk_size) as w:
        while active.any():
            ids = np.flatnonzero(active)
            t_ns += 20_000_000
            header = {"stamp": {"sec": t_ns // 10**9, "nanosec": t_ns % 10**9}, "frame_id": kind}
            w.write_env_step({
                "header": header, "env_id": ids, "episode": eps[ids], "step": steps[ids],
                "observation_size": env.observation_size, "observation": obs[ids].ravel(),
                "reward": rew[ids], "terminated": term[ids], "truncated": trunc[ids],
                "pole_length": env.pole_length[ids]}, log_time_ns=t_ns)
            actions = rng.integers(0, env.num_actions, n)
            w.write_action({"header": header, "env_id": ids, "episode": eps[ids],
                            "step": steps[ids], "action": actions[ids]}, log_time_ns=t_ns + 1)
            done = (term | trunc) & active
            for i in np.flatnonzero(done):
                mode, _ = plan[done_count[i]]
                w.write_episode_summary({
                    "header": header, "env_id": int(i), "episode": int(eps[i]), "mode": mode,
                    "episode_return": float(ret[i]), "discounted_return": 0.0,
                    "length": int(steps[i]), "terminated": bool(term[i]),
                    "pole_length": float(env.pole_length[i]), "algorithm": "r_reinforce",
                    "beta": -0.1, "training_episodes": 0}, log_time_ns=t_ns + 2)
                done_count[i] += 1
                if done_count[i] == len(plan):
                    active[i] = False
                else:
                    env.set_pole_length(plan[done_count[i]][1], env_ids=[i])
            nobs, nrew, nterm, ntrunc = env.step(actions)
            nobs = nobs.astype(np.float64)
            if done.any():  # next-step autoreset, as the env node does
                nobs[done] = env.reset(mask=done).astype(np.float64)[done]
                nrew[done], nterm[done], ntrunc[done] = 0.0, False, False
            steps = np.where(done, 0, steps + 1)
            eps = np.where(done, eps + 1, eps)
            ret = np.where(done, 0.0, ret + nrew)
            obs, rew, term, trunc = nobs, nrew, nterm, ntrunc
        if risk_report:
            groups = read_bag_groups(w)
            w.write_risk_report({
                "header": {"stamp": {"sec": t_ns // 10**9 + 1, "nanosec": 0}},
                "algorithm": "r_reinforce", "beta": -0.1, "alphas": [0.1, 0.9],
                "rows": [risk_summary(r, (0.1, 0.9)).as_risk_row(length)
                         for length, r in groups.items()]})
    return Path(path)


def read_bag_groups(writer):
    writer.end_episode()
    return read_bag(writer.path).returns_by_pole_length("eval")


CARTPOLE_PHASES = [("train", 0.5, 2), ("eval", 0.3, 3), ("eval", 0.8, 3)]
ACROBOT_PHASES = [("train", 1.0, 1), ("eval", 0.7, 1), ("eval", 1.3, 1)]


# ----------------------------------------------------------------------------- helpers
def run_replay(*argv):
    """`rsrl replay ARGV` in this process: (exit code, stdout, stderr)."""
    parser = argparse.ArgumentParser(prog="rsrl replay")
    replay.add_arguments(parser)
    args = parser.parse_args([str(a) for a in argv])
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = replay.main(args)
    return code, out.getvalue(), err.getvalue()


def run_cli(*argv):
    """`rsrl replay ARGV` as a process (the real exit code and streams)."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(SRC_PATHS + [env.get("PYTHONPATH", "")])
    return subprocess.run([sys.executable, "-m", "rsrl_bringup.cli", "replay", *map(str, argv)],
                          capture_output=True, text=True, env=env, timeout=60)


class Rrd:
    """The recording (and blueprint) of an .rrd, as {entity path: columns}."""

    def __init__(self, path):
        reader = rr_chunk.RrdReader(path)
        self.temporal, self.static = self._columns(reader.stream().collect())
        bp = reader.blueprints()
        self.blueprint = self._columns(reader.stream(store=bp[0]).collect())[0] if bp else {}

    @staticmethod
    def _columns(store):
        temporal, static = {}, {}
        for chunk in store.stream():
            target = static if chunk.is_static else temporal
            cols = target.setdefault(chunk.entity_path, {})
            batch = chunk.to_record_batch()
            for name, column in zip(batch.schema.names, batch.columns):
                if pa.types.is_timestamp(column.type):  # ns would not fit datetime.datetime
                    column = column.cast(pa.int64())
                cols.setdefault(name, []).extend(column.to_pylist())
        return temporal, static

    def entities(self):
        return set(self.temporal) | set(self.static)

    def rows(self, entity, episode=None):
        """Rows of a temporal entity as dicts, sorted by (episode, step) or frame."""
        cols = self.temporal[entity]
        rows = [dict(zip(cols, vals)) for vals in zip(*cols.values())]
        if episode is not None:
            rows = [r for r in rows if r["episode"] == episode]
        key = ("episode", "step") if "step" in cols else tuple(k for k in ("episode", "frame") if k in cols)
        return sorted(rows, key=lambda r: tuple(r[k] for k in key))

    def blueprint_values(self, column):
        """Every instance of a blueprint component, over all blueprint entities."""
        return [v for cols in self.blueprint.values() for row in cols.get(column, []) for v in row]

    def static_value(self, entity, column):
        """The (first) instance of a static component (each row is a list of instances)."""
        return self.static[entity][column][0][0]


@pytest.fixture(scope="module")
def cartpole(tmp_path_factory):
    d = tmp_path_factory.mktemp("cartpole")
    bag = record_run(d / "run.mcap", "CartPole", CARTPOLE_PHASES, seed=3)
    code, out, err = run_replay(bag, "-o", d / "run.rrd")
    assert code == 0, err
    return bag, d / "run.rrd", out


@pytest.fixture(scope="module")
def acrobot(tmp_path_factory):
    d = tmp_path_factory.mktemp("acrobot")
    return record_run(d / "run.mcap", "Acrobot", ACROBOT_PHASES, seed=5, max_episode_steps=120)


# ----------------------------------------------------------------------------- drawing.py
def test_cartpole_points_hand_computed():
    centre, pivot, tip = drawing.cartpole_points(1.0, math.pi / 6, 0.5)
    assert centre == pytest.approx([1.0, 0.0])
    assert pivot == pytest.approx([1.0, 0.06])
    # pole 2 * 0.5 = 1 m long at 30 degrees right of upright: (sin 30, cos 30) = (0.5, 0.8660254)
    assert tip == pytest.approx([1.5, 0.06 + 0.8660254038])
    _, _, tip = drawing.cartpole_points([-0.5, 0.0], [0.0, -math.pi / 2], [0.25, 0.8])
    assert tip == pytest.approx(np.array([[-0.5, 0.06 + 0.5], [-1.6, 0.06]]))
    assert (drawing.CART_WIDTH, drawing.CART_HEIGHT, drawing.AXLE_HEIGHT, drawing.POLE_WIDTH) \
        == pytest.approx((0.40, 0.24, 0.06, 0.08))


def test_acrobot_points_hand_computed():
    base, elbow, tip = drawing.acrobot_points(0.0, 0.0, 0.7)  # hanging straight down
    assert base == pytest.approx([0.0, 0.0])
    assert elbow == pytest.approx([0.0, -0.7])
    assert tip == pytest.approx([0.0, -1.7])
    _, elbow, tip = drawing.acrobot_points(math.pi / 2, 0.0, 0.8)  # link 1 horizontal, to +x
    assert elbow == pytest.approx([0.8, 0.0])
    assert tip == pytest.approx([1.8, 0.0])
    _, elbow, tip = drawing.acrobot_points(math.pi, math.pi / 2, 1.2)  # up, then elbow bent
    assert elbow == pytest.approx([0.0, 1.2])
    assert tip == pytest.approx([-1.0, 1.2])  # sin(3pi/2) = -1, -cos(3pi/2) = 0
    obs = [math.cos(0.3), math.sin(0.3), math.cos(-2.0), math.sin(-2.0), 0.0, 0.0]
    t1, t2 = drawing.acrobot_angles(obs)
    assert (t1, t2) == pytest.approx((0.3, -2.0))
    assert drawing.acrobot_extent(1.0) == ((-2.2, 2.2), (-2.2, 2.2))  # gymnasium's bound


# ----------------------------------------------------------------------------- the recording
def test_layout_entities_and_blueprint(cartpole):
    _, rrd_path, out = cartpole
    rrd = Rrd(rrd_path)
    for path in ("/system/env_0/cart", "/system/env_0/pole", "/system/env_0/axle",
                 "/system/env_0/caption", "/plots/env_0/pole_angle", "/plots/env_0/return",
                 "/plots/env_0/action", "/returns/train/l_0.500", "/returns/eval/l_0.300",
                 "/returns/eval/l_0.800"):
        assert path in rrd.temporal, path
    assert {"/system/env_0/track", "/risk/table", "/risk/chart", "/risk/distribution",
            "/info"} <= set(rrd.static)
    # CartPole's reward is 1 at every step: no flat reward plot
    assert "/plots/env_0/reward" not in rrd.entities()
    origins = set(rrd.blueprint_values("ViewBlueprint:space_origin"))
    assert {"/system/env_0", "/plots", "/returns", "/risk/chart", "/risk/distribution",
            "/risk/table", "/info"} <= origins
    assert rrd.blueprint_values("TimePanelBlueprint:timeline") == ["frame"]
    assert "wrote" in out and "rerun " in out


def rerun_query_matches(query_lines, origin, entity):
    """Rerun's entity-path filter (blueprint ViewContents): lines '+ expr' / '- expr' / 'expr',
    ``$origin`` substituted; an expression matches its path exactly or, ending in '/**', the
    path and everything under it. A '*' anywhere else is not supported and matches nothing
    ("other uses of * are not yet supported"). The most specific matching rule decides."""
    best = None
    for line in query_lines:
        line = line.strip()
        include = not line.startswith("-")
        expr = line.lstrip("+-").strip().replace("$origin", origin.rstrip("/"))
        if expr.endswith("/**"):
            base = expr[:-3]
            if "*" in base:
                continue
            hit = base == "" or entity == base or entity.startswith(base + "/")
            specificity = (len(base), 0)
        else:
            if "*" in expr:
                continue
            hit = entity == expr
            specificity = (len(expr), 1)
        if hit and (best is None or specificity >= best[0]):
            best = (specificity, include)
    return best is not None and best[1]


def view_queries(rrd):
    """{view display name: (origin, query lines)} read back from the recording's blueprint."""
    views = {}
    for path, cols in rrd.blueprint.items():
        if path.startswith("/view/") and path.count("/") == 2:
            query = rrd.blueprint.get(path + "/ViewContents", {}).get("ViewContents:query",
                                                                       [["$origin/**"]])
            views[cols["ViewBlueprint:display_name"][0][0]] = (
                cols["ViewBlueprint:space_origin"][0][0], query[0])
    return views


def test_every_view_shows_a_logged_entity(cartpole, acrobot, tmp_path):
    """Defect 1: `/plots/*/reward` matched nothing and the plots stayed empty."""
    assert not rerun_query_matches(["/plots/*/reward"], "/plots", "/plots/env_0/reward")
    assert rerun_query_matches(["$origin/**"], "/system/env_0", "/system/env_0/pole")
    assert not rerun_query_matches(["$origin/**", "- /a/b"], "/a", "/a/b")
    code, _, err = run_replay(acrobot, "-o", tmp_path / "a.rrd")
    assert code == 0, err
    for rrd in (Rrd(cartpole[1]), Rrd(tmp_path / "a.rrd")):
        views = view_queries(rrd)
        assert len(views) >= 8, views
        logged = rrd.entities()
        for name, (origin, query) in views.items():
            shown = [e for e in logged if rerun_query_matches(query, origin, e)]
            assert shown, f"view {name!r} (origin {origin}, query {query}) shows no logged entity"


def test_the_system_is_drawn_right_way_up(cartpole, acrobot, tmp_path):
    """Defect 2: Rerun's 2D y axis points down; an upright pole must have its tip above the
    axle in the view's coordinates (smaller y), inside the view's visual bounds."""
    bag, rrd_path, _ = cartpole
    rrd = Rrd(rrd_path)
    (y_top, y_bottom), = [tuple(b["y_range"]) for b in rrd.blueprint_values("VisualBounds2D:range")]
    ep = next(iter(read_bag(bag).episodes.values()))
    rows = rrd.rows("/system/env_0/pole", episode=ep.episode)
    upright = [i for i, o in enumerate(ep.observations) if abs(o[2]) < 0.05]
    assert upright
    for i in upright:
        (pivot, tip), = rows[i]["LineStrips2D:strips"]
        assert tip[1] < pivot[1] - 0.9 * 2 * ep.pole_length  # the tip well above the axle
        assert y_top <= tip[1] and pivot[1] <= y_bottom
    cart = rrd.rows("/system/env_0/cart", episode=ep.episode)[0]["LineStrips2D:strips"][0]
    assert cart[0][1] == cart[1][1] == 0.0 and pivot[1] < 0.0  # the axle above the cart's centre
    caption = rrd.rows("/system/env_0/caption", episode=ep.episode)[0]["Points2D:positions"][0]
    assert 0.3 < caption[1] < y_bottom  # below the track, over nothing that moves

    code, _, err = run_replay(acrobot, "-o", tmp_path / "a.rrd")
    assert code == 0, err
    arrd = Rrd(tmp_path / "a.rrd")
    goal_start, goal_end = arrd.static_value("/system/env_0/goal", "LineStrips2D:strips")
    assert goal_start[1] == goal_end[1] == -1.0  # the goal line 1 m ABOVE the fixed joint
    first = read_bag(acrobot).episodes_of(0, 0)[0]
    base, elbow, tip = arrd.rows("/system/env_0/links", episode=0)[0]["LineStrips2D:strips"][0]
    assert abs(math.atan2(first.observations[0][1], first.observations[0][0])) < 0.2  # hangs down
    assert base == [0.0, 0.0] and elbow[1] > 0.5 and tip[1] > elbow[1]  # ... so below the joint


def table_rows(markdown):
    """The data rows of the first markdown table, as lists of cells."""
    lines = [line for line in markdown.splitlines() if line.startswith("| ")]
    return [[c.strip() for c in line.strip("|").split("|")] for line in lines[1:]]


def test_risk_table_is_the_evaluators_report(tmp_path):
    """Defect 6: the table shown is the evaluator's RiskReport over the episodes it names
    (RiskRow.counted_*), not a recomputation over every eval episode in the bag."""
    src = record_run(tmp_path / "run.mcap", "CartPole", [("eval", 0.3, 4), ("eval", 0.8, 4)],
                     seed=11, risk_report=False)
    contents = read_bag(src)
    by_length = {}
    for ep in contents.finished_episodes("eval"):
        by_length.setdefault(ep.pole_length, []).append(ep)
    rows = []
    for length, eps in sorted(by_length.items()):
        counted = eps[1:]  # the evaluator left the first episode at each length out (a sweep)
        row = risk_summary([e.summary["episode_return"] for e in counted], (0.1, 0.9)).as_risk_row(length)
        row["counted_run_id"] = [e.run_id for e in counted]
        row["counted_env_id"] = [e.env_id for e in counted]
        row["counted_episode"] = [e.episode for e in counted]
        rows.append(row)
    bag = tmp_path / "with_report.mcap"
    shutil.copy(src, tmp_path / "copy.mcap")
    with BagWriter(bag, metadata={"source": "test_replay"}) as w:  # the run, then the report
        for ep in contents.episodes.values():
            for i, (step, obs, rew) in enumerate(zip(ep.steps, ep.observations, ep.rewards)):
                t = ep.step_log_times_ns[i]
                last = step == ep.length
                w.write_env_step({
                    "header": {"stamp": {"sec": t // 10**9, "nanosec": t % 10**9}, "frame_id": "CartPole"},
                    "env_id": [0], "episode": [ep.episode], "step": [step], "observation_size": 4,
                    "observation": obs, "reward": [rew], "terminated": [last and ep.terminated],
                    "truncated": [last and not ep.terminated], "pole_length": [ep.pole_length]},
                    log_time_ns=t)
            w.write_episode_summary(ep.summary, log_time_ns=t + 2)
        w.write_risk_report({"header": {"stamp": {"sec": t // 10**9 + 1, "nanosec": 0}},
                             "algorithm": "r_ac", "beta": -0.5, "alphas": [0.1, 0.9], "rows": rows},
                            log_time_ns=t + 3)
    recorded = read_bag(bag).risk_reports[-1]["rows"]
    assert [list(r["counted_episode"]) for r in recorded] == [r["counted_episode"] for r in rows]
    code, out, err = run_replay(bag, "-o", tmp_path / "m.rrd")
    assert code == 0, err
    table = Rrd(tmp_path / "m.rrd").static_value("/risk/table", "TextDocument:text")
    shown = table_rows(table)
    assert [c[:6] for c in shown] == [
        [f"{r['pole_length']:.3f}", str(r["num_episodes"]), f"{r['mean']:.2f}", f"{r['std']:.2f}",
         f"{r['cvar'][0]:.2f}", f"{r['cvar'][1]:.2f}"] for r in recorded]
    assert [c[1] for c in shown] == ["3", "3"]  # 3 counted of the 4 eval episodes per length
    assert "The evaluator's RiskReport" in table and "r_ac, beta -0.5" in table
    assert "largest difference 0" in table
    for r, cells in zip(rows, shown):  # the worst counted episode per length, to jump to
        worst = min(r["counted_episode"], key=lambda k: contents.episodes_of(0, k)[0].summary["episode_return"])
        assert cells[6].split()[0] == str(worst)
        assert f"episode {worst}, return" in out


def test_one_episode_is_read_through_the_index(cartpole, tmp_path):
    """--episode reads the summaries and the chosen episode's time window only."""
    bag, _, _ = cartpole
    full = read_bag(bag)
    key = [k for k, ep in full.episodes.items() if ep.summary and ep.summary["mode"] == "eval"][2]
    part = replay_episodes.read_episodes_indexed(bag, [key[2]], None)
    assert part is not None
    with_steps = [k for k, ep in part.episodes.items() if ep.steps]
    assert key in with_steps and len(with_steps) <= 3  # the window holds at most its neighbours
    for name in ("steps", "observations", "rewards", "action_steps", "actions", "summary"):
        assert getattr(part.episodes[key], name) == getattr(full.episodes[key], name), name
    assert {k: e.summary for k, e in part.episodes.items()} == {k: e.summary for k, e in full.episodes.items()}
    assert part.risk_reports == full.risk_reports
    code, out, err = run_replay(bag, "--episode", key[2], "-o", tmp_path / "one.rrd")
    assert code == 0, err
    assert "read through the MCAP index" in out
    rrd = Rrd(tmp_path / "one.rrd")
    assert set(rrd.temporal["/system/env_0/pole"]["episode"]) == {key[2]}
    # the learning curve still covers the whole run
    assert sum(len(rrd.temporal[e]["episode"]) for e in rrd.temporal if e.startswith("/returns/")) \
        == len(full.finished_episodes())


def test_one_row_per_recorded_step_and_the_pole_in_force(cartpole):
    bag, rrd_path, _ = cartpole
    contents = read_bag(bag)
    rrd = Rrd(rrd_path)
    eval_eps = [ep for ep in contents.episodes.values() if ep.summary["mode"] == "eval"]
    chosen = eval_eps[0]  # pole length 0.3, not the nominal 0.5
    assert chosen.pole_length == pytest.approx(0.3)
    rows = rrd.rows("/system/env_0/pole", episode=chosen.episode)
    assert [r["step"] for r in rows] == chosen.steps == list(range(chosen.length + 1))
    for r, obs in zip(rows, chosen.observations):
        x, theta, half = obs[0], obs[2], chosen.pole_length
        (pivot, tip), = r["LineStrips2D:strips"]
        # gymnasium's picture with y flipped: Rerun's 2D view has y pointing down
        assert pivot == pytest.approx([x, -GYM_AXLE])
        assert tip == pytest.approx([x + 2 * half * math.sin(theta), -(GYM_AXLE + 2 * half * math.cos(theta))])
        assert math.dist(pivot, tip) == pytest.approx(2 * 0.3)
    carts = rrd.rows("/system/env_0/cart", episode=chosen.episode)
    half_bar = drawing.CART_WIDTH / 2 - drawing.CART_HEIGHT / 2  # a bar as wide as the cart
    assert np.array([np.mean(c["LineStrips2D:strips"][0], axis=0) for c in carts]) == pytest.approx(
        np.array([[o[0], 0.0] for o in chosen.observations]), abs=1e-6)  # Rerun stores float32
    assert [math.dist(*c["LineStrips2D:strips"][0]) for c in carts] == pytest.approx([2 * half_bar] * len(carts))
    captions = rrd.rows("/system/env_0/caption", episode=chosen.episode)
    assert captions[3]["Points2D:labels"] == [f"episode {chosen.episode} (eval) · step 3 · half length 0.300 m"]
    # every step of every episode is drawn exactly once
    assert len(rrd.temporal["/system/env_0/pole"]["step"]) == sum(
        len(ep.steps) for ep in contents.episodes.values())

    angles = rrd.rows("/plots/env_0/pole_angle", episode=chosen.episode)
    assert [r["Scalars:scalars"][0] for r in angles] == pytest.approx(
        [math.degrees(o[2]) for o in chosen.observations])
    returns = rrd.rows("/plots/env_0/return", episode=chosen.episode)
    assert [r["Scalars:scalars"][0] for r in returns] == pytest.approx(np.cumsum(chosen.rewards))
    actions = rrd.rows("/plots/env_0/action", episode=chosen.episode)
    # the action recorded for the terminal step is ignored by the env, so it is not plotted
    assert [a["step"] for a in actions] == chosen.action_steps[:-1]
    assert [a["Scalars:scalars"][0] for a in actions] == chosen.actions[:-1]
    # drawn as recorded: no averaging of 0/1 pushes into 0.5 when zoomed out
    assert rrd.static_value("/plots/env_0/action", "SeriesLines:aggregation_policy") == 1  # Off


def test_learning_curve_and_charts(cartpole):
    bag, rrd_path, _ = cartpole
    contents = read_bag(bag)
    rrd = Rrd(rrd_path)
    groups = contents.returns_by_pole_length("eval")
    for length, returns in groups.items():
        pts = rrd.rows(f"/returns/eval/l_{length:.3f}")
        assert [p["Scalars:scalars"][0] for p in pts] == returns
        assert {"episode", "frame", "bag_time"} <= set(pts[0])  # on every timeline one starts on
        name = rrd.static_value(f"/returns/eval/l_{length:.3f}", "SeriesPoints:names")
        assert name == f"eval l = {length:.3f} m"
    # the learning curve spans the whole run, not a window around the cursor
    ranges = [r for r in rrd.blueprint_values("VisibleTimeRanges:ranges") if r["timeline"] == "episode"]
    assert ranges == [{"timeline": "episode", "range": {"start": None, "end": None}}]
    for entity in ("/risk/chart", "/risk/distribution"):
        png = rrd.static_value(entity, "EncodedImage:blob")
        assert bytes(png[:8]) == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000


def test_episode_env_and_topic_selection(cartpole, tmp_path):
    bag, _, _ = cartpole
    out = tmp_path / "sel.rrd"
    code, stdout, err = run_replay(bag, "-o", out, "--episode", 1, 3, "--env-id", 0,
                                   "--topics", "/env_step", "/episode_summary")
    assert code == 0, err
    rrd = Rrd(out)
    assert sorted({r["episode"] for r in rrd.rows("/system/env_0/pole")}) == [1, 3]
    assert "/plots/env_0/action" not in rrd.entities()  # /action was not read
    assert "replaying 2 selected" in stdout
    code, _, err = run_replay(bag, "-o", out, "--episode", 99)
    assert code == 2 and "episode 99 not in the bag" in err
    code, _, err = run_replay(bag, "-o", out, "--topics", "/nope")
    assert code == 2 and "topic /nope not in the bag" in err


def test_two_envs_share_frames(tmp_path):
    bag = record_run(tmp_path / "two.mcap", "CartPole", [("eval", 0.4, 2)], num_envs=2, seed=1,
                     risk_report=False)
    code, _, err = run_replay(bag, "-o", tmp_path / "two.rrd")
    assert code == 0, err
    rrd = Rrd(tmp_path / "two.rrd")
    f0 = {r["frame"] for r in rrd.rows("/system/env_0/pole")}
    f1 = {r["frame"] for r in rrd.rows("/system/env_1/pole")}
    assert f0 & f1  # the two environments of one EnvStep are drawn in the same frame
    assert len(f0) == len(rrd.temporal["/system/env_0/pole"]["frame"])


def test_acrobot_links_follow_the_recorded_link_length(acrobot, tmp_path):
    contents = read_bag(acrobot)
    chosen = next(ep for ep in contents.episodes.values() if ep.pole_length == pytest.approx(0.7))
    out = tmp_path / "acro.rrd"
    code, _, err = run_replay(acrobot, "-o", out, "--episode", chosen.episode)
    assert code == 0, err
    rows = Rrd(out).rows("/system/env_0/links", episode=chosen.episode)
    assert [r["step"] for r in rows] == chosen.steps
    l1 = 0.7
    for r, (c1, s1, c2, s2, *_) in zip(rows, chosen.observations):
        (base, elbow, tip), = r["LineStrips2D:strips"]
        # cos/sin of theta1 + theta2 by the angle-sum identities, no atan2; in view
        # coordinates (y down), so gymnasium's y = -l1 cos(theta1) is drawn at +l1 cos(theta1)
        s12, c12 = s1 * c2 + c1 * s2, c1 * c2 - s1 * s2
        assert base == pytest.approx([0.0, 0.0])
        assert elbow == pytest.approx([l1 * s1, l1 * c1], abs=1e-6)
        assert tip == pytest.approx([l1 * s1 + s12, l1 * c1 + c12], abs=1e-6)


# ----------------------------------------------------------------------------- bad input
def test_missing_file_and_not_mcap(tmp_path):
    result = run_cli(tmp_path / "nope.mcap")
    assert result.returncode == 2
    assert result.stderr.strip().splitlines() == [
        f"rsrl replay: error: no such file: {str(tmp_path / 'nope.mcap')!r}"]
    text = tmp_path / "notes.mcap"
    text.write_text("hello, not a bag\n")
    result = run_cli(text)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "is not an MCAP file" in lines[0] and "Traceback" not in result.stderr


def test_foreign_mcap(tmp_path):
    from mcap.writer import Writer

    path = tmp_path / "other.mcap"
    with open(path, "wb") as f:
        w = Writer(f)
        w.start(profile="", library="someone else")
        sid = w.register_schema("pose", "jsonschema", b'{"type": "object"}')
        cid = w.register_channel("/robot/pose", "json", sid)
        w.add_message(cid, log_time=1, publish_time=1, data=b'{"x": 1}')
        w.finish()
    result = run_cli(path)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "not an rsrl bag" in lines[0] and "/robot/pose [pose]" in lines[0]


def test_truncated_bag_replays_as_far_as_it_goes(tmp_path):
    # small chunks, so that the cut falls inside an episode (BagWriter also closes a chunk at
    # every episode end)
    bag = record_run(tmp_path / "run.mcap", "CartPole", CARTPOLE_PHASES, seed=3, chunk_size=2000)
    cut = tmp_path / "killed.mcap"
    data = bag.read_bytes()
    # the writer "killed" mid-chunk, no footer: about 40% in, at the first cut inside an episode
    # (where exactly the episodes end moves with the schemas' text, e.g. a field added to a .msg)
    for fraction in (0.4, 0.41, 0.42, 0.43, 0.44, 0.45):
        cut.write_bytes(data[: int(len(data) * fraction)])
        expected = read_bag(cut)
        partial = [ep for ep in expected.episodes.values() if not ep.finished]
        if partial:
            break
    assert expected.truncated and 0 < len(expected.episodes) < len(read_bag(bag).episodes)
    assert len(partial) == 1
    code, out, err = run_replay(cut, "-o", tmp_path / "killed.rrd", "--recover")
    assert code == 0, err
    assert "is truncated or damaged" in out and "Replaying it as far as it goes" in out
    assert f"{len(expected.finished_episodes())} complete episode(s)" in out
    assert (f"1 cut off (env 0 episode {partial[0].episode}: {len(partial[0].steps)} steps)"
            in out)
    rrd = Rrd(tmp_path / "killed.rrd")
    assert len(rrd.temporal["/system/env_0/pole"]["step"]) == sum(
        len(ep.steps) for ep in expected.episodes.values())
    assert "truncated" in rrd.static_value("/info", "TextDocument:text")
    recovered = tmp_path / "killed.recovered.mcap"
    assert recovered.exists() and not read_bag(recovered).truncated


def test_output_must_be_rrd_and_never_the_bag(cartpole):
    bag, _, _ = cartpole
    code, _, err = run_replay(bag, "-o", bag)
    assert code == 2 and "must be an .rrd file" in err
    assert bag.read_bytes()[:8] == b"\x89MCAP0\r\n"


# ----------------------------------------------------------------------------- Rerun's own loader
@pytest.mark.skipif(shutil.which("rerun") is None, reason="rerun CLI not on PATH")
def test_rerun_opens_the_bag_itself(cartpole, tmp_path):
    """What `rerun bags/<run>.mcap` shows without rsrl: the JointState topic becomes plots."""
    bag, _, _ = cartpole
    out = tmp_path / "native.rrd"
    subprocess.run(["rerun", "mcap", "convert", str(bag), "-o", str(out)], check=True,
                   capture_output=True, timeout=60)
    rrd = Rrd(out)
    contents = read_bag(bag)
    position = rrd.temporal["/env_state/env_0/position"]
    assert len(position["Scalars:scalars"]) == contents.message_counts["/env_step"]
    assert position["SeriesLines:names"][0] == ["cart", "pole"]
    first = contents.episodes_of(0, 0)[0].observations[0]
    assert position["Scalars:scalars"][0] == pytest.approx([first[0], first[2]])
    # the effort plot is not empty: the cart's force (+-10 N), the pole's 0
    effort = rrd.temporal["/env_state/env_0/effort"]["Scalars:scalars"]
    assert len(effort) == len(position["Scalars:scalars"])
    assert {tuple(e) for e in effort[1:]} <= {(-10.0, 0.0), (10.0, 0.0), (0.0, 0.0)}
    assert any(e[0] != 0.0 for e in effort)
    # custom rsrl types arrive only as raw struct columns
    assert "rsrl_msgs.msg.EnvStep:message" in rrd.temporal["/env_step"]


def test_viewers_listen_on_localhost_only(cartpole, tmp_path, monkeypatch):
    """--web / --spawn start the rerun viewer binary with --bind 127.0.0.1 (its default is 0.0.0.0)."""
    bag, _, _ = cartpole
    started = []

    class FakeViewer:
        def __init__(self, cmd, **kwargs):
            started.append((cmd, kwargs))
            self.pid = -1

        def wait(self, timeout=None):
            return 0

    monkeypatch.setattr(replay.subprocess, "Popen", FakeViewer)
    code, out, err = run_replay(bag, "-o", tmp_path / "w.rrd", "--web", "--web-port", 19999)
    assert code == 0, err
    code, _, err = run_replay(bag, "-o", tmp_path / "s.rrd", "--spawn")
    assert code == 0, err
    (web, web_kw), (native, native_kw) = started
    for cmd in (web, native):
        assert cmd[cmd.index("--bind") + 1] == "127.0.0.1"
        assert Path(cmd[0]).name.startswith("rerun") and cmd[-1].endswith(".rrd")
    assert web[web.index("--web-viewer-port") + 1] == "19999" and "--web-viewer" in web
    assert "--web-viewer" not in native
    assert web_kw["start_new_session"] and native_kw["start_new_session"]
    assert "http://127.0.0.1:19999/" in out


# ----------------------------------------------------------------------------- rsrl watch
def cartpole_step(episode, step, theta, length=0.5):
    return {"frame_id": "CartPole", "env_id": [0], "episode": [episode], "step": [step],
            "observation_size": 4, "observation": [0.1 * step, 0.0, theta, 0.0],
            "reward": [0.0 if step == 0 else 1.0], "pole_length": [length]}


def test_live_view_draws_the_newest_step_and_drops_the_rest(tmp_path):
    """The live view never queues: a step replaced before it was drawn is dropped, counted."""
    import rerun as rr
    import rerun.blueprint as rrb

    from rsrl_bringup.watch import LiveView

    rec = rr.RecordingStream("rsrl_watch_test")
    rec.save(str(tmp_path / "live.rrd"))
    view = LiveView(rec, rr, rrb)
    assert view.draw() is False  # nothing arrived yet
    for step in range(5):
        view.offer_step(cartpole_step(3, step, theta=0.01 * step), now_ns=1_000_000_000 + step)
    assert view.draw() is True and view.draw() is False  # the newest, once
    view.offer_step(cartpole_step(3, 5, theta=0.0, length=0.8), now_ns=2_000_000_000)
    assert view.draw()
    assert (view.received, view.drawn, view.dropped) == (6, 2, 4)
    view.episode({"mode": "eval", "pole_length": 0.8, "episode": 3, "episode_return": 42.0}, 3)
    report = {"algorithm": "r_ac", "beta": -0.5, "alphas": [0.1],
              "rows": [dict(risk_summary([42.0, 30.0], (0.1,)).as_risk_row(0.8),
                            counted_env_id=[0, 0], counted_episode=[2, 3])]}
    view.risk_report(report)
    rec.flush()
    rec.disconnect()
    rrd = Rrd(tmp_path / "live.rrd")
    poles = rrd.temporal["/system/env_0/pole"]
    assert rrd.rows("/system/env_0/pole")[0]["step"] == 4  # steps 0-3 were never drawn
    (pivot, tip), = poles["LineStrips2D:strips"][-1]
    assert tip[1] == pytest.approx(pivot[1] - 1.6, abs=1e-6)  # upright, 2 x 0.8 m above the axle
    assert rrd.rows("/returns/eval/l_0.800")[0]["Scalars:scalars"] == [42.0]
    table = rrd.static_value("/risk/table", "TextDocument:text")
    assert table_rows(table)[0][:5] == ["0.800", "2", "36.00", "8.49", "30.00"]
    for name, (origin, query) in view_queries(rrd).items():
        assert any(rerun_query_matches(query, origin, e) for e in rrd.entities()), name


@pytest.mark.ros
def test_rsrl_watch_follows_a_graph(tmp_path):
    """`rsrl watch --save` in its own process, fed by a publisher in a namespace."""
    import signal
    import time

    from ros_support import Process, spinning_node, wait_for

    from rsrl_msgs.msg import EnvStep, EpisodeSummary

    out = tmp_path / "watch.rrd"
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(SRC_PATHS + [env.get("PYTHONPATH", "")])
    watch = Process([sys.executable, "-m", "rsrl_bringup.cli", "watch", "--namespace", "/w1",
                     "--save", str(out), "--max-rate", "50"], tmp_path / "watch.log", env=env)
    try:
        with spinning_node("feeder", namespace="/w1") as node:
            steps = node.create_publisher(EnvStep, "env/step", 10)
            episodes = node.create_publisher(EpisodeSummary, "agent/episode", 10)
            wait_for(lambda: steps.get_subscription_count() and episodes.get_subscription_count(),
                     30, "rsrl watch to subscribe", process=watch)
            # 1.5 s of steps at 100 per second: the watch draws at most 50 a second, and a
            # clean-clone CI run once drew only steps 7 and 39 of 40 fed over 0.4 s (the watch
            # stalled for ~0.3 s), which a window this short cannot absorb
            for step in range(150):
                steps.publish(EnvStep(env_id=[0], episode=[1], step=[step], observation_size=4,
                                      observation=[0.0, 0.0, 0.02, 0.0], reward=[1.0],
                                      terminated=[False], truncated=[False], pole_length=[0.5]))
                time.sleep(0.01)
            episodes.publish(EpisodeSummary(env_id=0, episode=1, mode="train", episode_return=40.0,
                                            length=40, pole_length=0.5))
            time.sleep(0.5)
        os.killpg(watch.popen.pid, signal.SIGTERM)
        watch.popen.wait(20)
    finally:
        watch.kill()
    assert watch.popen.returncode == 0, watch.output
    assert "steps received" in watch.output
    rrd = Rrd(out)
    assert len(rrd.temporal["/system/env_0/pole"]["step"]) >= 5
    assert rrd.rows("/returns/train/l_0.500")[0]["Scalars:scalars"] == [40.0]
