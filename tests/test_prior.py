"""The prior's corpus (reference-env collection, captions, determinism, resume) and the stand-in prior
(ScoreModel in every composition mode, folder round trip and refusals, training, finetuning)."""

from __future__ import annotations

import dataclasses
import hashlib
import pathlib

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from a2a_jax.composition import CompositionConfig, compose, composed_eps_fn, indomain_score_model
from a2a_jax.config import load_config
from a2a_jax.data import format as fmt
from a2a_jax.data.collect import CollectConfig, collect
from a2a_jax.data.loaders import Demos
from a2a_jax.diffusion.sampling import ddim_sample
from a2a_jax.diffusion.schedule import ScheduleConfig, schedule_from_config
from a2a_jax.errors import UserError
from a2a_jax.models.indomain_unet import IndomainUNet, IndomainUNetConfig, init_params
from a2a_jax.prompts import corpus_captions, prompt_table
from a2a_jax.train.indomain import init_key
from a2a_jax.train.prior import (
    PriorConfig,
    PriorTrainConfig,
    corpus_latents,
    export_checkpoint,
    finetune_prior,
    init_prior,
    load_prior,
    save_prior,
    train_prior,
    training_clips,
)

TINY_MODEL = IndomainUNetConfig(frames=3, latent_size=8, model_channels=16, num_res_blocks=1, channel_mult=(1, 2),
                                attention_resolutions=(2,), head_channels=8, norm_groups=8, text_dim=16,
                                max_text_len=8, resampler_depth=1, resampler_latents=4, resampler_mean_pooled=2,
                                resampler_heads=2, resampler_head_dim=8, cross_attention=True)
TINY = PriorConfig(model=TINY_MODEL, frame_size=32, codec_factor=4, text_len=4)


def tiny_corpus(out: pathlib.Path, **changes) -> CollectConfig:
    cfg = load_config(CollectConfig, "collect_corpus_tiny", [f"out={out}", "render.height=32", "render.width=32"])
    return dataclasses.replace(cfg, **changes)


def files(root: pathlib.Path) -> dict[str, str]:
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    root = tmp_path_factory.mktemp("corpus") / "a"
    collect(tiny_corpus(root), log=lambda _: None)
    return root


# ------------------------------------------------------------------------------------- corpus


def test_captions_cover_all_50_tasks_and_reuse_the_animatediff_prompts():
    from ports.metaworld_ref import patch_metaworld

    patch_metaworld()
    from metaworld.env_dict import ALL_V3_ENVIRONMENTS_GOAL_HIDDEN

    captions = corpus_captions()
    assert sorted(captions) == sorted(k.removesuffix("-v3-goal-hidden") for k in ALL_V3_ENVIRONMENTS_GOAL_HIDDEN)
    assert len(captions) == 50 and len(set(captions.values())) == 50
    table = {t: p.animatediff for t, p in prompt_table().items() if p.domain == "metaworld"}
    assert len(table) == 14 and all(captions[t] == table[t] for t in table)
    assert all(c.startswith("a robot arm ") for c in captions.values())


def test_corpus_is_deterministic_captioned_and_in_another_domain(corpus, tmp_path):
    again = tmp_path / "b"
    collect(tiny_corpus(again), log=lambda _: None)
    assert files(again) == files(corpus)  # same config, same bytes (manifest and shards)
    demos = Demos(corpus)
    eps = demos.episodes()
    assert eps.frames.shape[2:] == (32, 32, 3) and set(eps.task) == {"drawer-open", "push"}
    assert demos.manifest["prompts"]["drawer-open"]["animatediff"] == prompt_table()["drawer-open"].animatediff
    assert demos.manifest["prompts"]["push"]["animatediff"] == corpus_captions()["push"]
    # the arm moves (frames change) and the two episodes of a task start from different resets
    assert np.abs(eps.frames[0, 0].astype(int) - eps.frames[0, eps.length[0]]).mean() > 1
    assert not np.array_equal(eps.frames[0, 0], eps.frames[1, 0])
    # another domain: the in-domain view (corner2, metaworld's colours) of the same state differs
    plain = tiny_corpus(tmp_path / "plain", render=dataclasses.replace(
        tiny_corpus(tmp_path).render, camera="corner2", camera_pos=(0.75, 0.075, 0.7), web_look=False), tasks=("push",))
    collect(plain, log=lambda _: None)
    other = Demos(plain.out).episodes()
    np.testing.assert_array_equal(other.actions, eps.actions[eps.task == "push"])  # same episodes ...
    assert np.abs(other.frames[0, 0].astype(int) - eps.frames[eps.task == "push"][0, 0]).mean() > 20  # ... other look


def test_corpus_resume_after_a_kill_equals_an_uninterrupted_collection(corpus, tmp_path, monkeypatch, kill_collect):
    root = tmp_path / "killed"
    kill_collect(at=2)
    with pytest.raises(KeyboardInterrupt):
        collect(tiny_corpus(root), log=lambda _: None)
    monkeypatch.undo()
    assert not fmt.read_manifest(root)["complete"]
    reports = collect(tiny_corpus(root), log=lambda _: None)
    assert [r.skipped for r in reports] == [True, False]
    assert files(root) == files(corpus)


def test_reference_source_refuses_noise_and_unknown_tasks(tmp_path):
    from a2a_jax.config import ConfigError
    from a2a_jax.data.collect import PolicySpec

    with pytest.raises(ConfigError, match="p_expert 1.0"):
        collect(tiny_corpus(tmp_path / "x", policies=(PolicySpec("bad", 0.5, 1),)), log=lambda _: None)
    with pytest.raises(ConfigError, match="unknown task"):
        collect(tiny_corpus(tmp_path / "y", tasks=("fly-away",)), log=lambda _: None)


# --------------------------------------------------------------------------------------- prior


def small_model():
    model = IndomainUNet(dataclasses.replace(TINY_MODEL, cross_attention=False))
    return indomain_score_model(model, init_params(model, init_key(3), text_len=4), schedule_from_config(ScheduleConfig()))


@pytest.mark.parametrize("mode", ["vanilla", "indomain", "pa", "ipa", "finetune"])
def test_prior_composes_in_every_mode_as_the_formula_says(mode):
    prior = init_prior(TINY, init_key(1))
    large, small = prior.score_model, small_model()
    assert (large.name, large.num_frames, large.latent_hw, large.jittable) == ("prior", 3, (8, 8), True)
    frames = np.random.default_rng(0).integers(0, 256, (2, 1, 32, 32, 3), np.uint8)
    z0 = prior.codec.encode(jnp.asarray(frames))[:, 0]
    cond = {"small": {"frame": z0, "text": jnp.ones((2, 4, 16))},
            "large": prior.cond(["a robot arm open a drawer", "a robot arm pushing a puck"], z0)}
    comp = CompositionConfig(mode)
    fn, jittable = composed_eps_fn(comp, small, large)
    x = jax.random.normal(jax.random.key(0), (2, 3, 8, 8, 4))
    t = jnp.array([10, 900])
    want = compose(comp, small.pair_fn(x, t, cond["small"]), large.pair_fn(x, t, cond["large"]))
    # eps_pairs' ε_c alone (B rows) against the pair's half (2B rows): float rounding apart
    np.testing.assert_allclose(np.asarray(fn(x, t, cond)), np.asarray(want), rtol=1e-5, atol=1e-5)
    if comp.uses_large:  # the prior's text matters: its conditional and unconditional halves differ
        c, u = large.pair_fn(x, t, cond["large"])
        assert float(jnp.abs(c - u).mean()) > 1e-4
    plan = ddim_sample(fn, large.schedule, x, cond, num_steps=3, jit=jittable)
    assert plan.shape == x.shape and bool(jnp.isfinite(plan).all())
    assert prior.codec.decode(plan).shape == (2, 3, 32, 32, 3)


def test_prior_folder_round_trip_and_refusals(tmp_path):
    prior = init_prior(TINY, init_key(2))
    save_prior(prior, tmp_path / "p")
    back = load_prior(tmp_path / "p")
    assert back.config == TINY
    for a, b in zip(jax.tree.leaves(prior.params), jax.tree.leaves(back.params)):
        np.testing.assert_allclose(np.asarray(b), np.asarray(a).astype(np.float16).astype(np.float32))
    with pytest.raises(UserError, match="has no prior.yaml"):
        load_prior(tmp_path / "nowhere")
    data = (tmp_path / "p" / "params.msgpack").read_bytes()
    (tmp_path / "p" / "params.msgpack").write_bytes(data[:-8] + b"corrupt!")
    with pytest.raises(UserError, match="does not match the sha256"):
        load_prior(tmp_path / "p")


def test_shipped_prior_loads_as_a_score_model():
    prior = load_prior()
    assert prior.config == PriorConfig() and prior.step > 0
    m = prior.score_model
    assert (m.num_frames, m.latent_hw) == (8, (16, 16))


def test_tiny_prior_trains_on_the_corpus_with_a_falling_loss_and_finetunes(corpus, tmp_path):
    episodes = corpus_latents(corpus, TINY)
    assert episodes["latents"].shape[2:] == (8, 8, 4) and episodes["latents"].dtype == np.float16
    clips = training_clips(episodes, TINY, 64)
    assert clips.latents.shape == (64, 4, 8, 8, 4) and set(clips.prompts) <= set(corpus_captions().values())
    cfg = PriorTrainConfig(prior=TINY, corpus=str(corpus), clips=64, steps=60, batch_size=8, out_dir=str(tmp_path / "run"),
                           log_every=20, ckpt_every=60, sample_every=0,
                           optim=dataclasses.replace(PriorTrainConfig().optim, lr=1e-3))
    train_prior(cfg, ("steps=30", "out_dir=x", "steps=60"))  # the README records a repeated key's last value
    rows = np.genfromtxt(tmp_path / "run" / "prior" / "metrics.csv", delimiter=",", names=True)
    assert list(rows["step"]) == [20, 40, 60] and rows["loss"][-1] < 0.7 * rows["loss"][0], rows
    loaded = load_prior(tmp_path / "run" / "prior")
    readme = (tmp_path / "run" / "prior" / "README.md").read_text()
    assert loaded.step == 60 and "a2a train-prior" in readme and f"the corpus `{corpus}`" in readme
    assert "a2a train-prior steps=60\n" in readme and "out_dir" not in readme
    mid = export_checkpoint(tmp_path / "run", tmp_path / "at60")  # newest checkpoint = the exported step
    again = load_prior(tmp_path / "at60")
    assert again.config == TINY and again.step == 60 and (tmp_path / "at60" / "metrics.csv").is_file()
    assert all(np.array_equal(a, b) for a, b in zip(jax.tree.leaves(again.params), jax.tree.leaves(loaded.params)))
    assert mid.step == 60
    tuned = finetune_prior(loaded, clips, tmp_path / "ft", steps=4, batch_size=4)
    assert tuned.step == 64
    moved = [float(np.abs(np.asarray(a) - np.asarray(b)).max()) for a, b in
             zip(jax.tree.leaves(tuned.params), jax.tree.leaves(loaded.params))]
    assert 0 < max(moved) < 0.01, max(moved)  # 4 AdamW steps of lr 1e-4 from the prior's weights, not from an init
