"""In-domain latent video model and its trainer, on the tiny config (one compile of each jitted fn)."""

import dataclasses
import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from a2a_jax import cli
from a2a_jax.checkpoints import Checkpoints, load_run
from a2a_jax.config import load_config
from a2a_jax.data.latents import LatentClips, load_latent_cache, save_latent_cache, synthetic_clips
from a2a_jax.diffusion import classifier_free_guidance as guided
from a2a_jax.diffusion import continued_denoising, make_schedule
from a2a_jax.models import IndomainUNet, drop_text, eps_fn, init_params, param_count
from a2a_jax.train.indomain import (
    INDOMAIN_RUN,
    IndomainTrainConfig,
    init_key,
    init_state,
    train,
    train_step,
)

SCHED = make_schedule()


@pytest.fixture(scope="module")
def tiny():
    cfg = load_config(IndomainTrainConfig, "indomain_tiny", ["sample_every=0", "log_every=1000"])
    data = synthetic_clips(8, cfg.model.frames, cfg.model.latent_size, 4, cfg.model.text_dim)
    model = IndomainUNet(cfg.model)
    state = init_state(init_key(0), model=model, optim=cfg.optim, text_len=4)
    return cfg, data, model, state.params


def _run(cfg, tmp_path, name, **kw):
    return dataclasses.replace(cfg, out_dir=str(tmp_path / name), **kw)


def test_paper_config_parameter_count():
    cfg = load_config(IndomainTrainConfig, "indomain")
    shapes = jax.eval_shape(lambda k: init_params(IndomainUNet(cfg.model), k), jax.random.key(0))
    assert param_count(shapes) == 108_841_144  # paper: ~109M


def test_optional_cross_attention_adds_text_cross_attention_layers(tiny):
    cfg, data, _, params = tiny
    model = IndomainUNet(dataclasses.replace(cfg.model, cross_attention=True))
    cross = jax.eval_shape(lambda k: init_params(model, k, text_len=4), jax.random.key(0))
    assert {"cross_q", "cross_kv", "cross_out"} <= set(cross["mid_attn"]) and "cross_q" not in params["mid_attn"]
    eps = jax.eval_shape(lambda p: eps_fn(model, p, SCHED)(data.latents[:2, 1:], jnp.array([1, 2]),
                                                    {"frame": data.latents[:2, 0], "text": data.text[:2]}), cross)
    assert eps.shape == data.latents[:2, 1:].shape


def test_wrong_latent_shapes_and_channels_are_named(tiny):
    _, data, model, params = tiny
    x = jnp.asarray(data.latents[:2, 1:])
    frame, text, t = jnp.asarray(data.latents[:2, 0]), jnp.asarray(data.text[:2]), jnp.array([1, 2])
    apply = lambda *a: model.apply({"params": params}, *a)
    with pytest.raises(ValueError, match=r"x_t must be .*got \(2, 4, 3, 16, 16\)"):
        apply(x.transpose(0, 4, 1, 2, 3), t, frame, text)  # channels-first
    with pytest.raises(ValueError, match=r"got \(2, 3, 16, 16, 3\)"):
        apply(x[..., :3], t, frame, text)
    with pytest.raises(ValueError, match=r"cond_frame must be .*got \(2, 16, 16, 8\)"):
        apply(x, t, jnp.concatenate([frame, frame], -1), text)
    with pytest.raises(ValueError, match=r"text_emb must be .*got \(2, 4, 7\)"):
        apply(x, t, frame, text[..., :7])
    with pytest.raises(ValueError, match=r"t must be \(B,\)"):
        apply(x, jnp.array(5), frame, text)
    with pytest.raises(ValueError, match="latent cache clips are"):
        LatentClips(data.latents[:, :, :8, :8], data.text, data.prompts).check_model(model.config)


def test_bfloat16_step_keeps_float32_params_loss_and_eps(tiny):
    cfg, data, _, params = tiny
    model = IndomainUNet(cfg.model, dtype=jnp.bfloat16)
    state = jax.eval_shape(lambda: init_state(init_key(0), model=model, optim=cfg.optim, text_len=4))
    new, metrics = jax.eval_shape(
        lambda s: train_step(s, data.latents, data.text, SCHED, 0, model=model, optim=cfg.optim, batch_size=4,
                             text_drop_prob=0.1, min_snr_gamma=5.0), state)
    assert {p.dtype for p in jax.tree.leaves(new.params)} == {jnp.dtype("float32")}
    assert metrics["loss"].dtype == jnp.float32
    eps = jax.eval_shape(lambda p: eps_fn(model, p, SCHED)(data.latents[:2, 1:], jnp.array([1, 2]),
                                                    {"frame": data.latents[:2, 0], "text": data.text[:2]}), params)
    assert eps.dtype == jnp.float32 and eps.shape == data.latents[:2, 1:].shape


def test_microbatches_change_memory_not_the_update(tiny):
    """Gradient accumulation over n parts: the same update as one batch (the noise is drawn for the
    whole batch), with less activation memory (XLA's memory analysis of the same programs)."""
    cfg, data, model, _ = tiny
    kw = dict(model=model, optim=cfg.optim, batch_size=8, text_drop_prob=0.5, min_snr_gamma=5.0)
    fresh = lambda: init_state(init_key(0), model=model, optim=cfg.optim, text_len=4)
    args = (data.latents, data.text, SCHED, np.int32(3))
    step = {n: train_step.lower(fresh(), *args, microbatches=n, **kw).compile() for n in (1, 2)}
    (one, m1), (two, m2) = (step[n](fresh(), *args) for n in (1, 2))
    np.testing.assert_allclose(m2["loss"], m1["loss"], rtol=1e-5)
    np.testing.assert_allclose(m2["grad_norm"], m1["grad_norm"], rtol=1e-4)
    for a, b in zip(jax.tree.leaves(two.params), jax.tree.leaves(one.params)):
        np.testing.assert_allclose(a, b, atol=0.05 * cfg.optim.lr)  # Adam: ±lr a step, sign-sensitive where |g| ~ eps
    temp = {n: c.memory_analysis().temp_size_in_bytes for n, c in step.items()}
    assert temp[2] < 0.75 * temp[1], temp


def test_cfg_weight_one_equals_the_conditional_prediction(tiny):
    _, data, model, params = tiny
    fn = eps_fn(model, params, SCHED)
    x = jax.random.normal(jax.random.key(1), data.latents[:2, 1:].shape)
    cond = {"frame": jnp.asarray(data.latents[:2, 0]), "text": jnp.asarray(data.text[:2])}
    t = jnp.array([100, 800])

    @jax.jit  # one batched forward (XLA merges the identical ones inside the two guided calls)
    def preds(x, t, cond):
        both = jax.tree.map(lambda a, b: jnp.concatenate([a, b]), drop_text(cond), cond)
        e_u, e_c = jnp.split(fn(jnp.concatenate([x, x]), jnp.concatenate([t, t]), both), 2)
        return e_c, e_u, guided(fn, 1.0, drop_text)(x, t, cond), guided(fn, 0.0, drop_text)(x, t, cond)

    e_c, e_u, w1, w0 = preds(x, t, cond)
    assert float(jnp.abs(e_c - e_u).mean()) > 1e-4  # the text matters, so the check below means something
    np.testing.assert_allclose(w1, e_c, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(w0, e_u, rtol=1e-5, atol=1e-5)


def test_cli_run_loss_falls_and_writes_logs_checkpoints_samples(tiny, tmp_path):
    out = tmp_path / "cli"
    assert cli.run(["train-indomain", "config=indomain_tiny", f"out_dir={out}", "steps=60", "log_every=20",
                               "ckpt_every=30", "sample_every=60", "sampler.num_steps=4"]) == 0
    rows = [json.loads(line) for line in (out / "metrics.jsonl").read_text().splitlines()]
    assert [r["step"] for r in rows] == [20, 40, 60]
    assert rows[-1]["loss"] < 0.6 * rows[0]["loss"], rows
    assert (out / "metrics.csv").read_text().startswith("step,loss,grad_norm,steps_per_s")
    assert sorted(p.name for p in (out / "checkpoints").iterdir() if p.name.isdigit()) == ["30", "60"]
    assert (out / "samples" / "step_0000060.gif").stat().st_size > 0
    run = load_run(out, INDOMAIN_RUN)
    assert run.config.steps == 60 and run.step == 60 and run.model.config == tiny[2].config
    assert jax.tree.structure(run.state.ema_params) == jax.tree.structure(tiny[3])


def test_killed_and_resumed_run_matches_an_uninterrupted_one_bit_exactly(tiny, tmp_path):
    cfg, data, _, _ = tiny
    cut = _run(cfg, tmp_path, "cut", steps=6, ckpt_every=3)
    train(cut, data)  # "killed" after step 6
    resumed = train(dataclasses.replace(cut, steps=12, resume=True), data)
    straight = train(_run(cfg, tmp_path, "straight", steps=12, ckpt_every=3), data)
    assert resumed.start_step == 6 and len(resumed.losses) == 6
    np.testing.assert_array_equal(resumed.losses, straight.losses[6:])
    for a, b in zip(jax.tree.leaves(resumed.state), jax.tree.leaves(straight.state)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    with pytest.raises(Exception, match="already has checkpoints"):
        train(dataclasses.replace(cut, steps=14), data)
    with pytest.raises(Exception, match="cannot resume .* seed"):
        train(dataclasses.replace(cut, steps=14, resume=True, seed=1), data)


def test_nan_loss_stops_naming_the_step_and_keeps_the_last_good_checkpoint(tiny, tmp_path):
    cfg, data, model, _ = tiny
    run = _run(cfg, tmp_path, "nan", steps=4, ckpt_every=2)
    train(run, data)
    poisoned = LatentClips(np.full_like(data.latents, np.nan), data.text, data.prompts)
    with pytest.raises(FloatingPointError, match=r"step 5; stopped\. Last good checkpoint: step 4"):
        train(dataclasses.replace(run, steps=8, resume=True), poisoned)
    assert Checkpoints(tmp_path / "nan").steps() == [2, 4]
    params = load_run(tmp_path / "nan", INDOMAIN_RUN).state.ema_params
    assert all(np.isfinite(np.asarray(p)).all() for p in jax.tree.leaves(params))


def test_a_corrupt_checkpoint_is_named_and_resume_falls_back_or_refuses(tiny, tmp_path, capsys):
    from test_runs import damage_checkpoint



    _, data, _, _ = tiny
    cache, out = tmp_path / "clips.npz", tmp_path / "run"
    save_latent_cache(cache, data)
    argv = ["train-indomain", "config=indomain_tiny", f"data.path={cache}", "sample_every=0", "log_every=2",
            "ckpt_every=2", f"out_dir={out}"]
    assert cli.main(argv + ["steps=4"]) == 0
    damage_checkpoint(out / "checkpoints" / "4", "flip")
    assert cli.main(argv + ["steps=6", "resume=true"]) == 0
    said = capsys.readouterr().out
    assert f"checkpoint step 4 in {out / 'checkpoints'} does not verify" in said and "does not match its sha256" in said
    assert "resuming from step 2, the newest checkpoint that verifies" in said
    assert [json.loads(line)["step"] for line in (out / "metrics.jsonl").read_text().splitlines()] == [2, 4, 6]
    assert (out / "unverified_checkpoints" / "4").is_dir()  # set aside, not deleted
    for step in Checkpoints(out).steps():
        damage_checkpoint(out / "checkpoints" / str(step), "truncate")
    assert cli.main(argv + ["steps=8", "resume=true"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "no checkpoint in" in err and "verifies (step 6: default/_METADATA" in err


def test_overfit_one_clip_reconstructs_it_by_continued_denoising(tiny, tmp_path):
    cfg, data, model, init = tiny
    one = LatentClips(np.repeat(data.latents[:1], 8, 0), np.repeat(data.text[:1], 8, 0), data.prompts[:1] * 8)
    result = train(_run(cfg, tmp_path, "overfit", steps=120, ckpt_every=120), one)
    clip = jnp.asarray(one.latents[:1])
    cond = {"frame": clip[:, 0], "text": jnp.asarray(one.text[:1])}

    @jax.jit
    def recon(params, key):
        return continued_denoising(eps_fn(model, params, SCHED), SCHED, clip[:, 1:], cond, key=key, noise_level=400, num_steps=10)

    err = lambda a: float(jnp.mean((a - clip[:, 1:]) ** 2))
    trained, untrained, noisy = [], [], []
    for i in range(4):
        out, x_t = recon(result.state.params, jax.random.key(10 + i))
        trained.append(err(out))
        noisy.append(err(x_t))
        untrained.append(err(recon(init, jax.random.key(10 + i))[0]))
    assert np.mean(trained) < 0.3 * np.mean(noisy), (trained, noisy)
    assert np.mean(trained) < 0.3 * np.mean(untrained), (trained, untrained)


def test_v_prediction_samples_from_pure_noise_stay_near_the_data_where_epsilon_ones_blow_up(tiny, tmp_path):
    """Trained alike on one clip (120 steps), the v-prediction model's DDIM samples from pure noise
    are within 2x the all-zeros error of the clip, the ε model's over 20x further: at t = 999 (ᾱ = 0.0016 under the SD betas) an ε error
    reaches x0 multiplied by sqrt((1 − ᾱ)/ᾱ) = 25. Both hand ε to the sampler (``eps_fn``)."""
    from a2a_jax.train.indomain import sample_clips

    cfg, data, _, _ = tiny
    one = LatentClips(np.repeat(data.latents[:1], 8, 0), np.repeat(data.text[:1], 8, 0), data.prompts[:1] * 8)
    clip = jnp.asarray(one.latents[:1])
    errors = {}
    for prediction in ("epsilon", "v_prediction"):
        run = dataclasses.replace(_run(cfg, tmp_path, prediction, steps=120, ckpt_every=120),
                                  model=dataclasses.replace(cfg.model, prediction=prediction))
        result = train(run, one)
        model = IndomainUNet(run.model)
        errors[prediction] = np.mean([float(jnp.mean((sample_clips(
            result.state.params, clip[:, 0], jnp.asarray(one.text[:1]), jax.random.key(i), SCHED, model=model,
            sampler=dataclasses.replace(cfg.sampler, num_steps=10, guidance=None)) - clip[:, 1:]) ** 2))
            for i in range(3)])
    zeros = float(jnp.mean(clip[:, 1:] ** 2))  # the error of predicting all-zero latents
    assert errors["v_prediction"] < 2 * zeros and errors["v_prediction"] < 0.05 * errors["epsilon"], (errors, zeros)


def test_latent_cache_round_trip(tiny, tmp_path):
    _, data, _, _ = tiny
    save_latent_cache(tmp_path / "cache.npz", LatentClips(data.latents.astype(np.float16), data.text, data.prompts))
    back = load_latent_cache(tmp_path / "cache.npz")
    np.testing.assert_allclose(back.latents, data.latents, atol=2e-3)
    assert back.prompts == data.prompts and back.latents.dtype == np.float32


def test_cli_trains_on_a_demos_folder_encoding_its_latent_cache_once(tiny, tmp_path, capsys):
    from test_runs import write_demos



    demos, out = tmp_path / "demos", tmp_path / "run"
    write_demos(demos, size=8 * tiny[0].model.latent_size, episodes=4)
    argv = ["train-indomain", "config=indomain_tiny", f"data.path={demos}", "data.clips=8", "sample_every=0",
            "log_every=1", f"out_dir={out}"]
    assert cli.main(argv + ["steps=2"]) == 0
    assert "encoding 8 clips" in capsys.readouterr().out
    cache = load_latent_cache(out / "latents.npz")
    assert cache.latents.shape == (8, 1 + tiny[0].model.frames, 16, 16, 4) and cache.source["clips"] == 8
    stamp = (out / "latents.npz").stat().st_mtime_ns
    assert cli.main(argv + ["steps=3", "resume=true"]) == 0
    assert "reusing the latent cache" in capsys.readouterr().out
    assert (out / "latents.npz").stat().st_mtime_ns == stamp
    assert [json.loads(line)["step"] for line in (out / "metrics.jsonl").read_text().splitlines()] == [1, 2, 3]


def test_cli_nan_stop_is_one_line_naming_the_step_and_checkpoint(tiny, tmp_path, capsys):


    _, data, _, _ = tiny
    bad = tmp_path / "nan.npz"
    save_latent_cache(bad, LatentClips(np.full_like(data.latents, np.nan), data.text, data.prompts))
    rc = cli.main(["train-indomain", "config=indomain_tiny", f"data.path={bad}", "steps=2", "sample_every=0",
                   f"out_dir={tmp_path / 'run'}"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1
    assert "non-finite loss nan at step 1; stopped. Last good checkpoint: none" in err


def test_dropped_text_gives_finite_moderate_gradients(tiny):
    """Classifier-free dropout zeroes a clip's text, so the Perceiver's keys of its tokens are 0:
    their normalization must pass gradient 0 there (jnp.linalg.norm's is NaN, F.normalize's 1e12)."""
    cfg, data, model, params = tiny
    fn = eps_fn(model, params, SCHED)
    x = jnp.asarray(data.latents[:2, 1:])
    dropped = drop_text({"frame": jnp.asarray(data.latents[:2, 0]), "text": jnp.asarray(data.text[:2])})
    grads = jax.grad(lambda p: jnp.mean(eps_fn(model, p, SCHED)(x, jnp.array([10, 900]), dropped) ** 2))(params)
    norm = float(jnp.sqrt(sum(jnp.sum(g ** 2) for g in jax.tree.leaves(grads))))
    assert np.isfinite(norm) and 0 < norm < 1e3
    assert jnp.isfinite(fn(x, jnp.array([10, 900]), dropped)).all()
