"""Adaptation trainers on tiny models: direct finetuning trains exactly the motion modules and its
loss falls, the saved MotionAdapter (non-default config) reloads equal through load_animatediff,
DreamBooth LoRA reloads as trained, changes AnimateDiff's output and scale 0 gives the base back,
a killed and resumed run equals an uninterrupted one, bad input is named."""

import dataclasses
import json
import pathlib

import jax
import jax.numpy as jnp
import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("diffusers")
pytest.importorskip("transformers")
pytest.importorskip("peft")
torch.set_num_threads(1)

from a2a_jax import cli  # noqa: E402
from a2a_jax.composition import CompositionConfig, composed_eps_fn  # noqa: E402
from a2a_jax.config import ConfigError, load_config  # noqa: E402
from a2a_jax.data import format as fmt  # noqa: E402
from a2a_jax.data.collect import CollectConfig, PolicySpec, build_manifest, plan_shards, shard_entry  # noqa: E402
from a2a_jax.data.format import DatasetError  # noqa: E402
from a2a_jax.train.indomain import LatentClips, load_latent_cache, save_latent_cache  # noqa: E402
from ports import adaptation  # noqa: E402
from ports.adaptation_config import DreamBoothConfig, FinetuneConfig  # noqa: E402
from ports.animatediff import (  # noqa: E402
    AnimateDiffConfig,
    animatediff_cond,
    animatediff_score_model,
    encode_prompts,
    load_animatediff,
    load_stable_diffusion,
)
from ports.tiny_checkpoints import build_tiny_animatediff  # noqa: E402

PX, FRAMES = 16, 8  # 16 px frames -> 8x8 latents (tiny VAE factor 2); 1 + 8 frames per clip
# A non-default MotionAdapter: save_motion_modules would drop these fields.
ADAPTER = dict(motion_transformer_layers_per_block=2, motion_transformer_layers_per_mid_block=2,
               motion_num_attention_heads=2, motion_max_seq_length=16)


def write_demos(root: pathlib.Path, tasks=("door-close", "drawer-open"), episodes=2, steps=12) -> pathlib.Path:
    """A dataset in the a2a collect format (no simulator): a bright square moving right, one row per episode."""
    cfg = CollectConfig(out=str(root), tasks=tasks, policies=(PolicySpec("expert", 1.0, episodes),),
                        batch_size=episodes, max_steps=steps)
    plans, done = plan_shards(cfg), {}
    for k, plan in enumerate(plans):
        frames = np.zeros((episodes, steps + 1, PX, PX, 3), np.uint8) + 40
        for e in range(episodes):
            for t in range(steps + 1):
                y, x = 2 + 5 * e + 2 * k % 4, t % (PX - 4)
                frames[e, t, y:y + 4, x:x + 4] = (220, 200 - 60 * k, 90)
        arrays = {"frames": frames, "actions": np.zeros((episodes, steps, 4), np.float32),
                  "rewards": np.zeros((episodes, steps), np.float32),
                  "success": np.zeros((episodes, steps), bool), "length": np.full(episodes, steps, np.int32)}
        fmt.write_npz(root / plan.file, arrays)
        done[plan.file] = shard_entry(plan, arrays, root / plan.file)
    fmt.write_manifest(root, build_manifest(cfg, plans, done))
    return root


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    root = tmp_path_factory.mktemp("adapt")
    demos = write_demos(root / "demos")
    paths = build_tiny_animatediff(root / "tiny", adapter=ADAPTER)
    return root, demos, paths


def ft_args(world, out, **changes) -> list[str]:
    """The ``a2a finetune config=finetune_tiny`` overrides of a run on the tiny world in ``out``."""
    root, demos, paths = world
    over = [f"out_dir={out}", f"data.demos={demos}", f"animatediff.base={paths['base']}",
            f"animatediff.motion_adapter={paths['motion_adapter']}", f"animatediff.latent_size={PX // 2}",
            "tiny_model=false"]
    return over + [f"{k}={v}" for k, v in changes.items()]


def ft_config(world, out, **changes) -> FinetuneConfig:
    return load_config(FinetuneConfig, "finetune_tiny", ft_args(world, out, **changes))


def db_config(world, out, **changes) -> DreamBoothConfig:
    root, demos, paths = world
    over = [f"out_dir={out}", f"data.demos={demos}", f"animatediff.base={paths['base']}",
            f"animatediff.latent_size={PX // 2}", "tiny_model=false"]
    over += [f"{k}={v}" for k, v in changes.items()]
    return load_config(DreamBoothConfig, "dreambooth_tiny", over)


def eval_loss(unet, scheduler, latents, text, seed=123) -> float:
    """Denoising loss on every cached clip at 8 fixed timesteps / noises (no dropout)."""
    g = torch.Generator().manual_seed(seed)
    x0 = torch.from_numpy(latents).permute(0, 4, 1, 2, 3)
    emb = torch.from_numpy(text).repeat_interleave(x0.shape[2], 0)
    losses = []
    with torch.no_grad():
        for t in np.linspace(50, 950, 8).astype(int):
            noise = torch.randn(x0.shape, generator=g)
            tt = torch.full((len(x0),), int(t))
            eps = unet(scheduler.add_noise(x0, noise, tt), tt, encoder_hidden_states=emb).sample
            losses.append(float(torch.mean((eps - noise) ** 2)))
    return float(np.mean(losses))


@pytest.fixture(scope="module")
def finetuned(world, tmp_path_factory):
    out = tmp_path_factory.mktemp("ft") / "run"
    base = load_animatediff(adaptation.animatediff_config(ft_config(world, out), out))
    run = adaptation.finetune(ft_config(world, out, steps=40, ckpt_every=40, log_every=10))
    return base, run


# ------------------------------------------------------------------------------ direct finetuning


def test_finetune_trains_exactly_the_motion_modules_and_its_loss_falls(finetuned):
    base, run = finetuned
    before = dict(base.unet.named_parameters())
    changed, same = [], []
    for name, p in run.model.unet.named_parameters():
        (changed if not torch.equal(p, before[name]) else same).append(name)
    motion = {n for n in before if "motion_modules" in n.split(".")}
    assert set(changed) == motion  # every motion-module tensor moved (AdamW), nothing else did
    assert all("motion_modules" not in n.split(".") for n in same) and len(same) > 100
    clips = load_latent_cache(run.run_dir / "latents.npz")
    assert clips.latents.shape == (8, 1 + FRAMES, PX // 2, PX // 2, 4) and clips.text.shape == (8, 77, 32)
    assert set(clips.prompts) <= {"a robot arm closing a door", "a robot arm open a drawer"}
    l0 = eval_loss(base.unet, base.scheduler, clips.latents, clips.text)
    l1 = eval_loss(run.model.unet, run.model.scheduler, clips.latents, clips.text)
    assert l1 < 0.8 * l0, (l0, l1)
    rows = [json.loads(r) for r in (run.run_dir / "metrics.jsonl").read_text().splitlines()]
    assert [r["step"] for r in rows] == [10, 20, 30, 40] and all(np.isfinite(r["loss"]) for r in rows)
    assert len(run.losses) == 40


def test_saved_motion_adapter_with_nondefault_config_reloads_equal_and_loads_as_finetune_mode(world, finetuned,
                                                                                              tmp_path):
    from diffusers import MotionAdapter

    root, _, paths = world
    _, run = finetuned
    saved = MotionAdapter.load_config(run.output)
    for k, v in ADAPTER.items():
        assert saved[k] == v, k
    # the config derived from the UNet alone equals the source adapter's (no field dropped)
    assert adaptation.motion_adapter_config(run.model.unet) == {
        k: (tuple(v) if isinstance(v, list) else v) for k, v in adaptation.source_adapter_config(paths["motion_adapter"]).items()
        if k != "conv_in_channels"}
    # diffusers' own save_motion_modules cannot write this adapter (it drops the transformer-layer counts)
    with pytest.raises(RuntimeError, match="state_dict"):
        run.model.unet.save_motion_modules(str(tmp_path / "diffusers_save"))
    cfg = AnimateDiffConfig(base=paths["base"], controlnet="", motion_lora="", motion_adapter=str(run.output), dtype="float32", device="cpu",
                            num_frames=1 + FRAMES, latent_size=PX // 2)
    back = load_animatediff(cfg)
    trained = run.model.unet.state_dict()
    reloaded = back.unet.state_dict()
    assert trained.keys() == reloaded.keys()
    assert all(torch.equal(trained[k], reloaded[k]) for k in trained)
    # composition mode "finetune" over the reloaded folder = CFG (w = 7.5) of the trained UNet in memory
    fn, jittable = composed_eps_fn(CompositionConfig("finetune"), None, animatediff_score_model(back))
    assert not jittable
    x = jax.random.normal(jax.random.key(0), (1, 1 + FRAMES, PX // 2, PX // 2, 4))
    t = jnp.array([500], jnp.int32)
    prompts = ["a robot arm closing a door"]
    eps = fn(x, t, {"large": animatediff_cond(back, prompts)})
    ref_c, ref_u = animatediff_score_model(run.model).pair_fn(x, t, animatediff_cond(run.model, prompts))
    np.testing.assert_allclose(np.asarray(eps), np.asarray(ref_u + 7.5 * (ref_c - ref_u)), rtol=1e-5, atol=1e-5)


# ------------------------------------------------------------------------------ DreamBooth LoRA


def test_dreambooth_lora_reloads_as_trained_changes_animatediff_and_scale_zero_is_the_base(world, tmp_path):
    _, _, paths = world
    run = adaptation.dreambooth(db_config(world, tmp_path / "db", steps=6))
    sd = run.model
    base_sd = load_stable_diffusion(AnimateDiffConfig(base=paths["base"], controlnet="", motion_lora="", dtype="float32", device="cpu"))
    trained = {n for m in (sd.unet, sd.text_encoder) for n, p in m.named_parameters() if p.requires_grad}
    assert trained and all("lora_" in n for n in trained)
    base_params = dict(base_sd.unet.named_parameters())
    for n, p in sd.unet.named_parameters():  # peft wraps targets as <name>.base_layer.weight
        if "lora_" not in n:
            assert torch.equal(p, base_params[n.replace(".base_layer", "")]), n
    assert (run.output / "pytorch_lora_weights.safetensors").is_file()

    # the saved LoRA (rank, alpha from its metadata) reproduces the trained UNet and text encoder
    lora_cfg = AnimateDiffConfig(base=paths["base"], controlnet="", motion_lora="", dtype="float32", device="cpu", dreambooth=str(run.output))
    back = load_stable_diffusion(lora_cfg)
    prompt = ["a [D] robot arm"]
    g = torch.Generator().manual_seed(0)
    x, t = torch.randn(2, 4, 8, 8, generator=g), torch.tensor([300, 700])
    with torch.no_grad():
        def image_eps(m):
            ids = m.tokenizer(prompt * 2, padding="max_length", max_length=77, return_tensors="pt").input_ids
            emb = m.text_encoder(ids)[0]
            return emb, m.unet(x, t, encoder_hidden_states=emb).sample
        (e_tr, y_tr), (e_back, y_back), (e_base, y_base) = image_eps(sd), image_eps(back), image_eps(base_sd)
    torch.testing.assert_close(e_back, e_tr, rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(y_back, y_tr, rtol=1e-5, atol=1e-6)
    assert float((y_tr - y_base).abs().max()) > 1e-4 and float((e_tr - e_base).abs().max()) > 1e-4

    # in AnimateDiff (mode dreambooth): the LoRA changes the output, scale 0 reproduces the base exactly
    def composed(**kw):
        ad = load_animatediff(AnimateDiffConfig(base=paths["base"], controlnet="", motion_lora="", motion_adapter=paths["motion_adapter"],
                                                dtype="float32", device="cpu", num_frames=3, latent_size=8, **kw))
        fn, _ = composed_eps_fn(CompositionConfig("dreambooth"), None, animatediff_score_model(ad))
        xj = jax.random.normal(jax.random.key(1), (1, 3, 8, 8, 4))
        return ad, np.asarray(fn(xj, jnp.array([400], jnp.int32), {"large": animatediff_cond(ad, prompt)}))

    (_, plain), (ad_lora, lora) = composed(), composed(dreambooth=str(run.output))
    _, off = composed(dreambooth=str(run.output), dreambooth_scale=0.0)
    assert np.abs(lora - plain).max() > 1e-4
    np.testing.assert_array_equal(off, plain)
    torch.testing.assert_close(encode_prompts(ad_lora, prompt)[0], e_tr[:1], rtol=1e-5, atol=1e-6)  # text LoRA too


# ------------------------------------------------------------------------------ resume, NaN, bad input


def _params_of(run):
    return {n: p.detach().clone() for n, p in run.model.unet.named_parameters() if p.requires_grad}


def test_killed_and_resumed_finetune_equals_uninterrupted(world, finetuned, tmp_path, monkeypatch):
    cache = finetuned[1].run_dir / "latents.npz"
    whole = adaptation.finetune(ft_config(world, tmp_path / "whole", steps=4, ckpt_every=2, log_every=1,
                                          **{"data.cache": cache}))
    real = adaptation.TorchCheckpoints.save

    def killed_after_step_2(store, step, state):
        path = real(store, step, state)
        if step == 2:
            raise KeyboardInterrupt("killed")
        return path

    monkeypatch.setattr(adaptation.TorchCheckpoints, "save", killed_after_step_2)
    cfg = ft_config(world, tmp_path / "split", steps=4, ckpt_every=2, log_every=1, **{"data.cache": cache})
    with pytest.raises(KeyboardInterrupt):
        adaptation.finetune(cfg)
    monkeypatch.setattr(adaptation.TorchCheckpoints, "save", real)
    with pytest.raises(ConfigError, match="resume=true"):
        adaptation.finetune(cfg)
    with pytest.raises(ConfigError, match="text_drop_prob was 0.1, now 0.2"):
        adaptation.finetune(dataclasses.replace(cfg, resume=True, text_drop_prob=0.2))
    resumed = adaptation.finetune(dataclasses.replace(cfg, resume=True))
    assert resumed.start_step == 2 and len(resumed.losses) == 2
    assert resumed.losses == whole.losses[2:]
    a, b = _params_of(whole), _params_of(resumed)
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    rows = lambda r: [(x["step"], x["loss"], x["grad_norm"]) for x in  # noqa: E731
                      map(json.loads, (r.run_dir / "metrics.jsonl").read_text().splitlines())]
    assert rows(resumed) == rows(whole) and [s for s, _, _ in rows(whole)] == [1, 2, 3, 4]
    sa = adaptation.TorchCheckpoints(whole.run_dir).restore(4, None)
    sb = adaptation.TorchCheckpoints(resumed.run_dir).restore(4, None)
    for pa, pb in zip(sa["optimizer"]["state"].values(), sb["optimizer"]["state"].values()):
        assert torch.equal(pa["exp_avg"], pb["exp_avg"]) and torch.equal(pa["exp_avg_sq"], pb["exp_avg_sq"])
    assert not list((tmp_path / "split" / "checkpoints").glob(".*"))  # no temp folder left behind


def test_a_corrupt_torch_checkpoint_is_skipped_on_resume_and_refused_when_none_verifies(world, finetuned, tmp_path,
                                                                                          capsys):
    from test_runs import damage_checkpoint

    changes = {"data.cache": finetuned[1].run_dir / "latents.npz", "steps": 4, "ckpt_every": 2, "log_every": 1,
               "keep_checkpoints": 3}
    whole = adaptation.finetune(ft_config(world, tmp_path / "run", **changes))
    ckpts = tmp_path / "run" / "checkpoints"
    damage_checkpoint(ckpts / "step_0000004", "flip")
    resumed = adaptation.finetune(ft_config(world, tmp_path / "run", resume=True, **changes))
    said = capsys.readouterr().out
    assert "checkpoint step 4 in" in said and "state.safetensors does not match its sha256" in said
    assert resumed.start_step == 2 and resumed.losses == whole.losses[2:]
    for step in (2, 4):
        damage_checkpoint(ckpts / f"step_{step:07d}", "truncate")
    assert cli.main(["finetune", "config=finetune_tiny", *ft_args(world, tmp_path / "run", resume="true", **changes)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "verifies (step 4: state.json does not match its sha256" in err


def test_a_pickle_in_a_run_folder_is_refused_and_never_run(world, finetuned, tmp_path, capsys):
    """A crafted ``state.pt`` (a pickle that would create a file when loaded) is never unpickled."""
    import pickle
    import shutil

    marker = tmp_path / "pwned"

    class Crafted:
        def __reduce__(self):
            return open, (str(marker), "w")

    argv = ["finetune", "config=finetune_tiny", *ft_args(world, tmp_path / "run", steps=2, ckpt_every=2,
                                                          **{"data.cache": finetuned[1].run_dir / "latents.npz"})]
    assert cli.main(argv) == 0
    step = tmp_path / "run" / "checkpoints" / "step_0000002"
    shutil.rmtree(step)
    step.mkdir()
    (step / "state.pt").write_bytes(pickle.dumps({"step": Crafted()}))
    capsys.readouterr()
    assert cli.main(argv + ["steps=4", "resume=true"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "no checkpoint in" in err and "has no checksums.json" in err, err
    assert not marker.exists()


def test_nan_loss_stops_naming_the_step(world, finetuned, tmp_path):
    clips = load_latent_cache(finetuned[1].run_dir / "latents.npz")
    bad = clips.latents.copy()
    bad[:] = np.nan
    save_latent_cache(tmp_path / "nan.npz", LatentClips(bad, clips.text, clips.prompts))
    with pytest.raises(FloatingPointError, match="non-finite loss nan at step 1; stopped. Last good checkpoint: none"):
        adaptation.finetune(ft_config(world, tmp_path / "nan", **{"data.cache": tmp_path / "nan.npz"}))


def test_bad_input_is_named(world, finetuned, tmp_path):
    root, demos, paths = world
    with pytest.raises(DatasetError, match="no dataset at .*nowhere"):
        adaptation.finetune(ft_config(world, tmp_path / "a", **{"data.demos": tmp_path / "nowhere"}))
    with pytest.raises(DatasetError, match="no dataset at .*nowhere"):
        adaptation.dreambooth(db_config(world, tmp_path / "b", **{"data.demos": tmp_path / "nowhere"}))
    with pytest.raises(FileNotFoundError, match="base .*missing_sd.* does not exist"):
        adaptation.finetune(ft_config(world, tmp_path / "c", **{"animatediff.base": tmp_path / "missing_sd"}))
    with pytest.raises(FileNotFoundError, match="Stable Diffusion 1.5 base .*missing_sd.* does not exist"):
        adaptation.dreambooth(db_config(world, tmp_path / "d", **{"animatediff.base": tmp_path / "missing_sd"}))
    with pytest.raises(ConfigError, match="animatediff.base is empty"):
        adaptation.finetune(ft_config(world, tmp_path / "e", **{"animatediff.base": '""'}))
    with pytest.raises(ConfigError, match=r"unknown key\(s\) \['basee'\] in animatediff"):
        adaptation.finetune(ft_config(world, tmp_path / "f", **{"animatediff.basee": "x"}))
    with pytest.raises(ConfigError, match="drop animatediff.lcm_lora"):
        adaptation.finetune(ft_config(world, tmp_path / "j", **{"animatediff.lcm_lora": "lcm.safetensors"}))
    with pytest.raises(ConfigError, match="precision must be one of"):
        adaptation.finetune(ft_config(world, tmp_path / "g", precision="float8"))
    small = LatentClips(np.zeros((2, 3, 8, 8, 4), np.float32), np.zeros((2, 77, 32), np.float32), ("a", "b"))
    save_latent_cache(tmp_path / "short.npz", small)
    with pytest.raises(ValueError, match=r"short.npz holds latents \(2, 3, 8, 8, 4\).*needs \(N, 9, h, w, 4\)"):
        adaptation.finetune(ft_config(world, tmp_path / "h", **{"data.cache": tmp_path / "short.npz"}))
    assert cli.main(["finetune", f"out_dir={tmp_path / 'i'}", "precision=float8"]) == 2


def test_configs_and_cli_verbs():
    for name in ("finetune", "finetune_tiny"):
        load_config(FinetuneConfig, name)
    for name in ("dreambooth", "dreambooth_tiny"):
        load_config(DreamBoothConfig, name)
    full = load_config(FinetuneConfig, "finetune")
    assert full.optim.lr == 1e-4 and full.text_drop_prob == 0.1 and full.data.frames == 8
    assert load_config(DreamBoothConfig, "dreambooth").data.stills == 20
