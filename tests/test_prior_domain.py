"""The prior-in-its-own-domain table (a2a_jax.eval.prior_domain): the held-out datasets' configs,
the errors on a tiny dataset with an untrained tiny prior, reuse, and the acceptance rule."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from a2a_jax.config import ConfigError
from a2a_jax.eval.prior_domain import (
    COLUMNS,
    MOTION,
    PriorDomainConfig,
    acceptance,
    heldout_configs,
    motion,
    prior_domain_report,
    prior_tasks,
)
from a2a_jax.models.indomain_unet import IndomainUNetConfig
from a2a_jax.train.prior import PriorConfig, init_prior, save_prior
from ports.corpus_views import episode_view, free_pose, near_indomain

TINY = PriorConfig(model=IndomainUNetConfig(
    frames=3, latent_size=8, model_channels=16, num_res_blocks=1, channel_mult=(1, 2), attention_resolutions=(2,),
    head_channels=8, norm_groups=8, text_dim=16, max_text_len=8, resampler_depth=1, resampler_latents=4,
    resampler_mean_pooled=2, resampler_heads=2, resampler_head_dim=8, cross_attention=True),
    frame_size=32, codec_factor=4, text_len=4)


def errors(prior: float, wrong: float, still: float) -> dict[str, float]:
    return {"prior": prior, "wrong caption": wrong, "no motion": still, "codec floor": 0.001}


def test_acceptance_needs_every_task_below_no_motion_and_the_mean_below_the_wrong_caption():
    good = {"own views": {"a": errors(0.002, 0.003, 0.004), "b": errors(0.003, 0.003, 0.005)},
            "held-out view": {"a": errors(0.002, 0.004, 0.003), "b": errors(0.002, 0.002, 0.003)}}
    ok, line = acceptance(good)
    assert ok and line.startswith("prior acceptance: PASS") and "2/2 tasks" in line
    one_task = {**good, "held-out view": {**good["held-out view"], "b": errors(0.004, 0.005, 0.003)}}
    ok, line = acceptance(one_task)
    assert not ok and "held-out view: beats no motion on 1/2 tasks (not on b)" in line
    text_blind = {**good, "own views": {t: errors(0.002, 0.002, 0.004) for t in "ab"}}
    ok, line = acceptance(text_blind)
    assert not ok and "own views: beats no motion on 2/2 tasks, mean 0.0020 vs 0.0020 with a wrong caption (not better)" in line


def test_heldout_datasets_are_another_seed_and_the_heldout_view_is_no_corpus_view(tmp_path):
    assert len(prior_tasks()) == 14 and prior_tasks()[0] == "assembly"
    cfg = PriorDomainConfig(corpus="collect_corpus_web")
    own, held = heldout_configs(cfg, tmp_path, 64).values()
    assert own.seed == held.seed == 1 and own.tasks == held.tasks == prior_tasks()
    assert own.views.looks and own.views == dataclasses.replace(own.views)  # the corpus' own view distribution
    assert held.views == cfg.heldout_view and held.render.camera == "" and held.render.height == 64
    view = episode_view(held.views, "reach", 0, 1)
    p, d = free_pose(view.lookat, view.distance, view.azimuth, view.elevation)
    assert not view.camera and not near_indomain(p, d, 25, 0.2) and (view.azimuth, view.elevation) == (200.0, -25.0)
    one_camera = heldout_configs(PriorDomainConfig(corpus="collect_corpus"), tmp_path, 32)["own views"]
    assert one_camera.render.camera == "corner3" and one_camera.render.web_look and one_camera.render.height == 32
    with pytest.raises(ConfigError, match="another"):
        heldout_configs(PriorDomainConfig(seed=0), tmp_path, 64)
    with pytest.raises(ConfigError, match="not a corpus config"):
        heldout_configs(PriorDomainConfig(corpus="collect_tiny"), tmp_path, 64)


def test_report_measures_both_datasets_and_reuses_them(tmp_path):
    prior = init_prior(TINY)
    path = save_prior(prior, tmp_path / "prior")
    cfg = PriorDomainConfig(corpus="collect_corpus_tiny", tasks=("drawer-open",), episodes=1, clips=2, num_steps=2)
    logs = []
    text = prior_domain_report(cfg, str(path), prior, tmp_path / "pd", logs.append)
    assert "### own views" in text and "### held-out view" in text and "prior acceptance:" in text
    saved = __import__("json").loads((tmp_path / "pd" / "errors.json").read_text())["results"]
    for name in ("own views", "held-out view"):
        e = saved[name]["drawer-open"]
        assert set(e) == set(COLUMNS + MOTION) and all(0.0 < v < 1.0 for v in e.values())
        assert e["codec floor"] < e["no motion"]  # the clips move
        assert e["prior"] != e["wrong caption"]  # the caption reaches the model
    assert not np.isclose(saved["own views"]["drawer-open"]["no motion"], saved["held-out view"]["drawer-open"]["no motion"])
    again = prior_domain_report(cfg, str(path), prior, tmp_path / "pd", logs.append)
    assert again == text and any("reusing" in m for m in logs)


def test_motion_is_the_mean_change_from_frame_0():
    video = np.zeros((2, 3, 4, 4, 3), np.uint8)
    video[:, 1] = 51  # 0.2 of full scale
    video[:, 2, :2] = 255  # half the pixels at full scale
    assert motion(video) == pytest.approx((0.2 + 0.5) / 2)
    assert motion(video[:, :1].repeat(3, axis=1)) == 0.0
