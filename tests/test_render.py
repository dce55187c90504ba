"""Our renderer draws a given physics state exactly as metaworld's own ``render()``."""

import mujoco
import numpy as np

from ports.metaworld_ref import make_reference_env, reference_policy, reference_state, task_constants
from ports.render import HostRenderer, RenderConfig


def _reference_frame(task, steps, size):
    env = make_reference_env(task, seed=3)
    env.render_mode = "rgb_array"
    env.mujoco_renderer.width = env.mujoco_renderer.height = size
    env.model.vis.global_.offwidth = env.model.vis.global_.offheight = size
    env.mujoco_renderer.camera_id = env.model.camera("corner2").id
    env.model.cam_pos[env.model.camera("corner2").id] = [0.75, 0.075, 0.7]
    obs, _ = env.reset()
    policy = reference_policy(task)
    for _ in range(steps):
        obs, *_ = env.step(policy.get_action(obs))
    return env.render(), reference_state(env)


def test_frame_matches_metaworld_render():
    task, size = "drawer-open", 96
    reference, state = _reference_frame(task, 25, size)
    model = mujoco.MjModel.from_xml_path(task_constants(task)["xml"])
    batch = lambda x: x[None]
    raw = HostRenderer(model, RenderConfig(size, size, flip_vertical=False)).render(
        *(batch(state[k]) for k in ("qpos", "mocap_pos", "mocap_quat", "body_pos", "site_pos")))
    assert raw.shape == (1, size, size, 3) and raw.dtype == np.uint8
    np.testing.assert_array_equal(raw[0], reference)
    upright = HostRenderer(mujoco.MjModel.from_xml_path(task_constants(task)["xml"]),
                           RenderConfig(size, size)).render(
        *(batch(state[k]) for k in ("qpos", "mocap_pos", "mocap_quat", "body_pos", "site_pos")))
    np.testing.assert_array_equal(upright[0], reference[::-1])
    assert reference.std() > 10  # a real picture, not a blank frame


def test_a_camera_the_scene_lacks_is_named_with_the_scenes_cameras():
    import pytest

    from a2a_jax.config import ConfigError

    model = mujoco.MjModel.from_xml_string('<mujoco><worldbody><camera name="side"/></worldbody></mujoco>')
    with pytest.raises(ConfigError, match=r"camera 'corner2' is not in this scene \(its cameras: \['side'\]\)"):
        HostRenderer(model, RenderConfig(32, 32))


def test_gif_keeps_every_frame_close_to_its_colours(tmp_path):
    import imageio.v2 as imageio

    from a2a_jax.video import write_video

    y, x = np.mgrid[:32, :48]
    scene = np.stack([4 * x, 6 * y, 2 * (x + y)], -1).astype(np.uint8)  # smooth shading, as rendered frames
    frames = np.stack([scene] * 5)
    for i, f in enumerate(frames):  # a red square moving right: every frame differs
        f[8:16, 4 + 6 * i:12 + 6 * i] = (220, 30, 30)
    write_video(tmp_path / "v.gif", frames, fps=10)
    back = np.stack([np.asarray(f)[..., :3] for f in imageio.mimread(tmp_path / "v.gif")])
    assert back.shape == frames.shape
    err = np.abs(back.astype(int) - frames)
    assert err.mean() < 4 and err[:, 8:16].max() < 40, (err.mean(), err[:, 8:16].max())
