"""Drawing Pendulum and the MuJoCo tasks (rsrl_bringup.drawing_continuous): right way up, and
every geom where MuJoCo itself puts it."""
import numpy as np
import pytest
import rerun as rr

from rsrl_bringup import drawing_continuous as dc
from rsrl_bringup.drawing import to_view
from rsrl_env_node.env_kinds import make_env


def test_pendulum_is_upright_at_zero_and_turns_counter_clockwise():
    pivot, tip = dc.pendulum_points(np.array([0.0, np.pi / 2, np.pi]), 1.5)
    np.testing.assert_allclose(pivot, 0.0)
    np.testing.assert_allclose(tip, [[0.0, 1.5], [-1.5, 0.0], [0.0, -1.5]], atol=1e-12)
    assert to_view(tip)[0, 1] == -1.5   # upright = up on screen: Rerun's 2D y points down
    theta = dc.pendulum_angle(np.array([[np.cos(0.3), np.sin(0.3), 0.0]], dtype=np.float32))
    np.testing.assert_allclose(theta, [0.3], rtol=1e-6)


@pytest.mark.parametrize("torque, turn", [(1.5, 1.0), (-2.0, -1.0), (5.0, 1.0)])
def test_pendulum_torque_arrow_turns_with_the_torque(torque, turn):
    arrow = dc.pendulum_torque_arrow(torque)
    arc = arrow[:-3]
    # signed angle swept along the arc: + is counter-clockwise (world y up)
    angles = np.unwrap(np.arctan2(arc[:, 1], arc[:, 0]))
    assert np.sign(angles[-1] - angles[0]) == turn
    radius = np.linalg.norm(arc, axis=1)
    np.testing.assert_allclose(radius, 0.5 * min(abs(torque), 2.0) / 2.0)
    assert len(dc.pendulum_torque_arrow(0.0)) == 0


@pytest.mark.parametrize("kind", ["InvertedPendulum", "InvertedDoublePendulum", "Hopper"])
def test_geoms_from_body_poses_are_where_mujoco_puts_them(kind):
    env = make_env(kind, 1, seed=1)
    env.reset()
    rng = np.random.default_rng(0)
    for _ in range(5):
        env.step(rng.uniform(-1, 1, size=(1, env.spec.action_size)))
    model, data = env.envs[0].model, env.envs[0].data
    geoms = dc.geoms_of(model)
    centres, quats = dc.geom_poses(geoms, *env.body_poses(0))
    np.testing.assert_allclose(centres, data.geom_xpos, atol=1e-12)
    np.testing.assert_allclose(dc.quat_to_matrix(quats), data.geom_xmat.reshape(-1, 3, 3), atol=1e-12)
    capsules = geoms.types == dc.GEOM_CAPSULE
    assert capsules.sum() >= 2
    start, length = dc.capsule_ends(geoms, centres, quats)
    axis = data.geom_xmat.reshape(-1, 3, 3)[:, :, 2]
    np.testing.assert_allclose(start + axis * length[:, None] / 2, data.geom_xpos, atol=1e-12)


def test_log_functions_write_a_recording(tmp_path):
    rec = rr.RecordingStream("rsrl_test_drawing")
    rec.save(str(tmp_path / "drawing.rrd"))
    dc.log_pendulum_bounds(rec, rr, "/system/env_0")
    dc.log_pendulum(rec, rr, "/system/env_0", 0.4, 1.2, -1.0, caption="Pendulum l = 1.2 m")
    env = make_env("Hopper", 1, seed=0)
    env.reset()
    dc.log_mujoco_scene(rec, rr, "/mujoco")
    dc.log_mujoco(rec, rr, "/mujoco/env_0", dc.geoms_of(env.envs[0].model), *env.body_poses(0))
    rec.flush()
    assert (tmp_path / "drawing.rrd").stat().st_size > 1000
