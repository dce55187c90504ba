"""The web-like corpus (configs/collect_corpus_web*.yaml, ports/corpus_views.py): no frame is
rendered from the in-domain pose or in the in-domain look, views are a deterministic function
of (seed, task, episode), recorded camera poses are the renderer's, action noise is per episode."""

from __future__ import annotations

import dataclasses
import hashlib
import pathlib

import mujoco
import numpy as np
import pytest

from a2a_jax.config import ConfigError, load_config
from a2a_jax.data import format as fmt
from a2a_jax.data.collect import CollectConfig, collect
from ports.corpus_views import (
    CORPUS_CAMERAS,
    INDOMAIN_DIR,
    INDOMAIN_POS,
    View,
    ViewsConfig,
    episode_view,
    free_pose,
    near_indomain,
)
from ports.textures import LOOKS, Look, apply_look


def web_tiny(out: pathlib.Path, **changes) -> CollectConfig:
    cfg = load_config(CollectConfig, "collect_corpus_web_tiny", [f"out={out}", "render.height=32", "render.width=32"])
    return dataclasses.replace(cfg, **changes)


@pytest.fixture(scope="module")
def web(tmp_path_factory):
    root = tmp_path_factory.mktemp("web") / "a"
    collect(web_tiny(root), log=lambda _: None)
    return root


def _model():
    from ports.metaworld_ref import make_reference_env

    return mujoco.MjModel.from_xml_path(make_reference_env("reach").model_name)


def test_indomain_pose_is_corner2_moved_and_the_corpus_cameras_keep_out_of_its_cone():
    model = _model()
    data = mujoco.MjData(model)
    model.cam_pos[model.camera("corner2").id] = (0.75, 0.075, 0.7)  # the official move (RenderConfig's default)
    mujoco.mj_forward(model, data)
    axis = lambda name: -data.cam_xmat[model.camera(name).id].reshape(3, 3)[:, 2]
    np.testing.assert_allclose(data.cam_xpos[model.camera("corner2").id], INDOMAIN_POS)
    np.testing.assert_allclose(axis("corner2"), INDOMAIN_DIR, atol=1e-7)
    cfg = ViewsConfig()
    # corner4 sits exactly at the in-domain pose: the rule catches it; the corpus cameras pass it
    assert near_indomain(data.cam_xpos[model.camera("corner4").id], axis("corner4"), cfg.cone_deg, cfg.min_distance)
    for name in CORPUS_CAMERAS:
        assert not near_indomain(data.cam_xpos[model.camera(name).id], axis(name), cfg.cone_deg, cfg.min_distance), name
    # the rule's two parts: a direction 20 degrees off the axis is near, 30 degrees is not; a close position is near
    tilt = lambda deg: np.cos(np.radians(deg)) * INDOMAIN_DIR + np.sin(np.radians(deg)) * np.array([0.0, 0.0, 1.0])
    far = INDOMAIN_POS + 1.0
    assert near_indomain(far, tilt(20) / np.linalg.norm(tilt(20)), 25, 0.2)
    assert not near_indomain(far, tilt(30), 25, 0.2)
    assert near_indomain(INDOMAIN_POS + 0.1, -INDOMAIN_DIR, 25, 0.2)


def test_views_are_deterministic_per_episode_and_random_poses_avoid_the_cone():
    cfg = load_config(CollectConfig, "collect_corpus_web").views
    views = [episode_view(cfg, "door-open", e, 0) for e in range(400)]
    assert views == [episode_view(cfg, "door-open", e, 0) for e in range(400)]
    assert views != [episode_view(cfg, "door-open", e, 1) for e in range(400)]
    assert views[:20] != [episode_view(cfg, "drawer-open", e, 0) for e in range(20)]
    free = [v for v in views if not v.camera]
    assert 0.6 < len(free) / len(views) < 0.8  # random_poses 0.7
    poses = [free_pose(v.lookat, v.distance, v.azimuth, v.elevation) for v in free]
    assert not near_indomain(np.array([p for p, _ in poses]), np.array([d for _, d in poses]), 25, 0.2).any()
    assert {v.look for v in views} == set(cfg.looks) and {v.noise for v in views} == {0.0, 0.1, 0.3}
    assert {v.camera for v in views if v.camera} == set(CORPUS_CAMERAS)
    # with the cone opened to 180 degrees no pose qualifies: refused in one line
    with pytest.raises(ConfigError, match="cone"):
        episode_view(dataclasses.replace(cfg, cameras=(), cone_deg=180.0), "reach", 0, 0)


def test_every_look_differs_from_the_in_domain_look():
    base = _model()
    assert Look() not in LOOKS.values()
    for name, look in LOOKS.items():
        model = _model()
        apply_look(model, look)
        changed = (np.abs(model.geom_rgba - base.geom_rgba).max() > 0.05 or np.abs(model.light_diffuse - base.light_diffuse).max() > 0.05)
        assert changed, name


def test_no_corpus_frame_is_rendered_from_the_indomain_pose_or_look(web):
    from ports.metaworld_corpus import LOOK_NAMES

    cfg = web_tiny(web)
    manifest = fmt.read_manifest(web)
    assert manifest["complete"] and manifest["config"]["views"]["looks"] == list(cfg.views.looks)
    seen_free = seen_named = 0
    for entry in manifest["shards"]:
        shard = fmt.read_shard(web, entry)
        valid = np.arange(shard["frames"].shape[1])[None] <= shard["length"][:, None]  # (E, T+1)
        pos, direction, look = shard["cam_pos"][valid], shard["cam_dir"][valid], shard["look"][valid]
        assert len(pos) == valid.sum() > 0
        np.testing.assert_allclose(np.linalg.norm(direction, axis=-1), 1.0, atol=1e-5)
        assert not near_indomain(pos, direction, cfg.views.cone_deg, cfg.views.min_distance).any(), entry["file"]
        assert all(LOOKS[LOOK_NAMES[i]] != Look() for i in look)
        for j in range(entry["episodes"]):  # each episode shows the view its (seed, task, index) gives
            view = episode_view(cfg.views, entry["task"], entry["index"] * cfg.batch_size + j, cfg.seed)
            assert LOOK_NAMES[shard["look"][j, 0]] == view.look
            if view.camera:
                seen_named += 1
            else:
                seen_free += 1
                p, d = free_pose(view.lookat, view.distance, view.azimuth, view.elevation)
                np.testing.assert_allclose(shard["cam_pos"][j, : shard["length"][j] + 1], np.broadcast_to(p, (shard["length"][j] + 1, 3)), atol=1e-5)
                np.testing.assert_allclose(shard["cam_dir"][j, 0], d, atol=1e-6)
    assert seen_free and seen_named  # the tiny config draws both kinds


def test_recorded_pose_is_the_renderers_camera_and_noise_is_per_episode():
    import jax

    from ports.metaworld_corpus import ReferenceEnvs
    from ports.render import RenderConfig

    env = ReferenceEnvs("reach")
    views = [View("web", 0.0, camera="behindGripper"), View("hue_60", 0.3, "", (0.0, 0.6, 0.05), 1.2, 30.0, -40.0)]
    env.set_views(views)
    try:
        state = env.reset(jax.random.PRNGKey(0), 2)
        config = RenderConfig(height=32, width=32, camera="", camera_pos=None, fast=True)
        for j in range(2):
            one = jax.tree_util.tree_map(lambda x: x[j:j + 1], state)
            frame = env.render(one, config)
            gl = env.renderers[dataclasses.replace(config, flip_vertical=False), views[j].look].renderer.scene.camera
            forward = np.asarray(gl[0].forward)
            np.testing.assert_allclose(state.cam_dir[j], forward / np.linalg.norm(forward), atol=1e-5)
            centre = (np.asarray(gl[0].pos) + np.asarray(gl[1].pos)) / 2  # the two eyes straddle the camera
            np.testing.assert_allclose(state.cam_pos[j], centre, atol=1e-3)
            assert frame.shape == (1, 32, 32, 3) and frame.std() > 5
        key = jax.random.PRNGKey(3)
        noisy = env.policy(state, key)
        env.set_views(None)
        expert = env.policy(state, key)
        np.testing.assert_array_equal(noisy[0], expert[0])  # noise std 0
        assert np.abs(noisy[1] - expert[1]).max() > 0.05 and np.abs(noisy).max() <= 1.0
    finally:
        env.close()


def test_web_corpus_is_deterministic_and_refuses_views_beside_a_fixed_camera(web, tmp_path):
    again = tmp_path / "b"
    collect(web_tiny(again, tasks=("door-close",)), log=lambda _: None)
    digest = lambda p: hashlib.sha256(p.read_bytes()).hexdigest()
    for shard in (again / "shards" / "door-close").iterdir():
        assert digest(shard) == digest(web / "shards" / "door-close" / shard.name)
    cfg = web_tiny(tmp_path / "x")
    with pytest.raises(ConfigError, match="views replace render.camera"):
        collect(dataclasses.replace(cfg, render=dataclasses.replace(cfg.render, camera="corner3")), log=lambda _: None)
    with pytest.raises(ConfigError, match="in-domain view"):
        collect(dataclasses.replace(cfg, views=dataclasses.replace(cfg.views, cameras=("corner4",))), log=lambda _: None)
    with pytest.raises(ConfigError, match="unknown look"):
        collect(dataclasses.replace(cfg, views=dataclasses.replace(cfg.views, looks=("plain",))), log=lambda _: None)
