"""The paper's two stacks on tiny checkpoints laid out as the public repositories: they load as the
official code loads them (SparseCtrl, motion LoRA, AnimateLCM LoRA), and our samplers equal
diffusers' own pipelines with the same weights, prompts, noise and scheduler."""

import jax
import jax.numpy as jnp
import numpy as np
import PIL.Image
import pytest

torch = pytest.importorskip("torch")
diffusers = pytest.importorskip("diffusers")
pytest.importorskip("peft")
torch.set_num_threads(1)

from a2a_jax.composition import CompositionConfig, composed_eps_fn  # noqa: E402
from a2a_jax.diffusion import ddim_sample, lcm_sample  # noqa: E402
from a2a_jax.pretrained import AnimateDiffConfig  # noqa: E402
from ports.animatediff import animatediff_cond, animatediff_score_model, encode_frames, load_animatediff  # noqa: E402
from ports.tiny_checkpoints import build_paper_checkpoints  # noqa: E402

F, HW, PROMPT = 3, 8, "a robot arm closing a door"
NEGATIVE = "bad quality, worse quality"


@pytest.fixture(scope="module")
def stacks(tmp_path_factory):
    root = tmp_path_factory.mktemp("checkpoints")
    return root, build_paper_checkpoints(root)


def _load(fields, **kw):
    return load_animatediff(AnimateDiffConfig(**{**fields, "dtype": "float32", "device": "cpu", "num_frames": F,
                                                 "latent_size": HW, **kw}))


def test_public_layout_file_names(stacks):
    root, fields = stacks
    names = sorted(str(p.relative_to(root)) for p in root.rglob("*") if p.is_file())
    for want in ["stable-diffusion-v1-5/model_index.json", "stable-diffusion-v1-5/unet/diffusion_pytorch_model.safetensors",
                 "stable-diffusion-v1-5/text_encoder/model.safetensors", "stable-diffusion-v1-5/tokenizer/vocab.json",
                 "stable-diffusion-v1-5/scheduler/scheduler_config.json",
                 "animatediff-motion-adapter-v1-5-3/config.json",
                 "animatediff-motion-adapter-v1-5-3/diffusion_pytorch_model.safetensors",
                 "animatediff-sparsectrl-rgb/diffusion_pytorch_model.safetensors",
                 "animatediff-motion-lora-v1-5-3/diffusion_pytorch_model.safetensors",
                 "epiCRealism/unet/diffusion_pytorch_model.safetensors",
                 "AnimateLCM/diffusion_pytorch_model.safetensors", "AnimateLCM/AnimateLCM_sd15_t2v_lora.safetensors"]:
        assert want in names
    assert fields["animatelcm"]["motion_lora"] == "" and fields["animatelcm"]["lcm_lora"].endswith(
        "AnimateLCM/AnimateLCM_sd15_t2v_lora.safetensors")


def test_motion_lora_and_lcm_lora_load_as_the_official_code_loads_them(stacks):
    _, fields = stacks
    ad = _load(fields["animatediff"])
    assert ad.pipeline.get_list_adapters()["unet"] == ["motion_lora"] and ad.controlnet is not None
    assert type(ad.scheduler).__name__ == "DDIMScheduler"
    lcm = _load(fields["animatelcm"])
    assert lcm.pipeline.get_list_adapters()["unet"] == ["lcm-lora"] and type(lcm.scheduler).__name__ == "LCMScheduler"
    # every LoRA tensor reached a layer: the UNet's output moves with the adapter's scale
    x, t = jax.random.normal(jax.random.key(0), (1, F, HW, HW, 4)), jnp.array([500], jnp.int32)
    obs = encode_frames(ad, np.full((1, 1, 16, 16, 3), 128, np.uint8))[:, 0]
    eps = lambda m: np.asarray(animatediff_score_model(m).pair_fn(x, t, animatediff_cond(m, [PROMPT], obs))[0])
    on = eps(ad)
    ad.pipeline.set_adapters(["motion_lora"], [0.0])
    assert np.abs(on - eps(ad)).max() > 1e-4
    for m, lora in ((ad, ad.cfg.motion_lora), (lcm, lcm.cfg.lcm_lora)):  # one LoRA layer per (down, up) pair
        n_pairs = sum(k.endswith(("lora.down.weight", "lora_down.weight")) for k in _safetensors(lora))
        assert sum("lora_A" in n for n, _ in m.unet.named_parameters()) == n_pairs > 0


def _safetensors(path):
    from safetensors.torch import load_file

    path = __import__("pathlib").Path(path)
    return load_file(path / "diffusion_pytorch_model.safetensors" if path.is_dir() else path)


def test_published_lora_key_formats_land_on_the_modules_they_name(stacks):
    """The motion LoRA's attention-processor keys (``to_out_lora`` -> ``to_out.0``) and the AnimateLCM
    LoRA's kohya keys (attention and ResNet convolutions, alpha / rank scaling) reach the named
    layers with the file's tensors."""
    from ports.tiny_checkpoints import kohya_lora_keys, motion_lora_keys

    _, fields = stacks
    for fields_, adapter, keys in ((fields["animatediff"], "motion_lora", motion_lora_keys),
                                   (fields["animatelcm"], "lcm-lora", kohya_lora_keys)):
        m = _load(fields_)
        f = _safetensors(m.cfg.motion_lora or m.cfg.lcm_lora)
        layers = {n: mod for n, mod in m.unet.named_modules() if hasattr(mod, "lora_A") and adapter in mod.lora_A}
        kinds = {type(mod.base_layer).__name__ for mod in layers.values()}
        assert len(layers) == sum(k.endswith("down.weight") for k in f) and "Linear" in kinds
        assert ("Conv2d" in kinds) == (adapter == "lcm-lora")
        for name, mod in layers.items():
            down, up = keys(name)[:2]
            torch.testing.assert_close(mod.lora_A[adapter].weight, f[down])
            torch.testing.assert_close(mod.lora_B[adapter].weight, f[up])
            # alpha / rank = 1 (kohya alpha = rank; none in the diffusers file), times the official scale
            assert mod.scaling[adapter] == pytest.approx(m.cfg.lcm_lora_scale if m.cfg.lcm_lora else m.cfg.motion_lora_scale)
        assert any(n.endswith("to_out.0") for n in layers)


def _reference(fields, pipeline_cls, **extra):
    """diffusers' own pipeline from the same folders, set up as the official code does."""
    kw = dict(torch_dtype=torch.float32)
    adapter = diffusers.MotionAdapter.from_pretrained(fields["motion_adapter"], **kw)
    if fields["controlnet"]:
        extra["controlnet"] = diffusers.SparseControlNetModel.from_pretrained(fields["controlnet"], **kw)
    return pipeline_cls.from_pretrained(fields["base"], motion_adapter=adapter, **extra, **kw)


def test_vanilla_ddim_equals_diffusers_sparsectrl_pipeline(stacks):
    _, fields = stacks
    f = fields["animatediff"]
    ad = _load(f)
    ref = _reference(f, diffusers.AnimateDiffSparseControlNetPipeline)
    ref.load_lora_weights(f["motion_lora"], adapter_name="motion_lora")
    ref.scheduler = diffusers.DDIMScheduler.from_pretrained(f["base"], subfolder="scheduler", clip_sample=False,
                                                            timestep_spacing="linspace", beta_schedule="linear",
                                                            steps_offset=1)
    frame = np.random.default_rng(0).integers(0, 256, (1, 1, 16, 16, 3), dtype=np.uint8)
    obs = encode_frames(ad, frame)[:, 0]  # (1, h, w, 4): the SparseCtrl condition, one posterior sample
    # the pipeline's own VAE step draws a fresh posterior sample: hand it the same latent instead
    ref.prepare_image = lambda *a, **k: torch.from_numpy(np.array(obs)).permute(0, 3, 1, 2)[:, :, None]
    x_T = jax.random.normal(jax.random.key(1), (1, F, HW, HW, 4))
    want = ref(prompt=PROMPT, negative_prompt=NEGATIVE, num_frames=F, num_inference_steps=5, guidance_scale=2.5,
               conditioning_frames=[PIL.Image.new("RGB", (16, 16))], controlnet_frame_indices=[0],
               latents=torch.from_numpy(np.array(x_T)).permute(0, 4, 1, 2, 3).contiguous(), output_type="latent").frames
    fn, jittable = composed_eps_fn(CompositionConfig("vanilla"), None, animatediff_score_model(ad))
    ours = ddim_sample(fn, ad.schedule, x_T, {"large": animatediff_cond(ad, [PROMPT], obs)}, num_steps=5, jit=jittable)
    want = want.permute(0, 2, 3, 4, 1).numpy()
    assert np.abs(want - np.asarray(x_T)).max() > 0.1  # the comparison can fail
    np.testing.assert_allclose(np.asarray(ours), want, rtol=1e-4, atol=2e-4)


def test_lcm_sampler_equals_diffusers_animatediff_pipeline_with_lcm_scheduler(stacks):
    _, fields = stacks
    f = {**fields["animatelcm"], "controlnet": ""}
    ad = _load(f)
    ref = _reference(f, diffusers.AnimateDiffPipeline)
    ref.scheduler = diffusers.LCMScheduler.from_config(ref.scheduler.config, beta_schedule="linear")
    lora = ad.cfg.lcm_lora
    ref.load_lora_weights(lora.rsplit("/", 1)[0], weight_name=lora.rsplit("/", 1)[1], adapter_name="lcm-lora")
    ref.set_adapters(["lcm-lora"], [0.8])
    steps = 4
    gen = torch.Generator().manual_seed(0)
    x_T = torch.randn((1, 4, F, HW, HW), generator=gen)
    noise = torch.stack([torch.randn((1, 4, F, HW, HW), generator=gen) for _ in range(steps - 1)])
    # given latents, the pipeline draws only LCMScheduler.step's noise (every step but the last) from its
    # generator: the same draws as ``noise`` when it starts where x_T's draw ended
    gen2 = torch.Generator().manual_seed(0)
    torch.randn((1, 4, F, HW, HW), generator=gen2)
    want = ref(prompt=PROMPT, negative_prompt=NEGATIVE, num_frames=F, num_inference_steps=steps, guidance_scale=2.5,
               latents=x_T.clone(), generator=gen2, output_type="latent").frames.permute(0, 2, 3, 4, 1).numpy()
    to_jax = lambda t: jnp.asarray(t.permute(*range(t.ndim - 4), -3, -2, -1, -4).numpy())  # channels last
    fn, jittable = composed_eps_fn(CompositionConfig("vanilla"), None, animatediff_score_model(ad))
    ours = lcm_sample(fn, ad.schedule, to_jax(x_T), {"large": animatediff_cond(ad, [PROMPT])}, num_steps=steps,
                      noise=to_jax(noise), jit=jittable)
    np.testing.assert_allclose(np.asarray(ours), want, rtol=1e-4, atol=2e-4)
    other = lcm_sample(fn, ad.schedule, to_jax(x_T), {"large": animatediff_cond(ad, [PROMPT])}, num_steps=steps,
                       key=jax.random.key(3), jit=jittable)
    assert np.abs(np.asarray(other) - want).max() > 1e-2  # the re-noising draws matter: the comparison can fail


def test_torch_score_under_jit_and_a_missing_cond_entry_say_what_to_do(stacks):
    from a2a_jax.errors import UserError

    _, fields = stacks
    ad = _load({**fields["animatediff"], "controlnet": ""})
    fn, jittable = composed_eps_fn(CompositionConfig("vanilla"), None, animatediff_score_model(ad))
    x_T = jnp.zeros((1, F, HW, HW, 4))
    with pytest.raises(UserError, match="pass jit=jittable"):
        ddim_sample(fn, ad.schedule, x_T, {"large": animatediff_cond(ad, [PROMPT])}, num_steps=2)
    with pytest.raises(UserError, match=r"'vanilla' score: cond has no 'large' entry"):
        ddim_sample(fn, ad.schedule, x_T, {"small": {}}, num_steps=2, jit=jittable)
