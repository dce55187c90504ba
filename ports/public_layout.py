"""A working folder laid out as a user has it for the paper's tables, built from configs (random
weights, nothing downloaded), and each table's overrides for a few units of work.

:func:`build_public_layout` writes under ``root``: ``checkpoints/<public repo>`` (every public
checkpoint of both stacks, :func:`ports.tiny_checkpoints.build_paper_checkpoints`), the runs the
configs in ``configs/paper/`` name (``runs/indomain`` and ``runs/indomain_suboptimal``: an
in-domain model after one step; ``runs/finetune/motion_adapter``: the adapter copied;
``runs/dreambooth/lora``: a LoRA file; ``runs/idm``: an IDM after one epoch), one expert demo
each of a seen and an unseen task (``outputs/demos/fvd``, 64 px), and ``text.npz``: the in-domain
prompts' stand-in text embeddings for the rewards. ``size="tiny"``: CPU-sized models (SD's VAE
factor 8: 64 px frames -> 8x8 latents); ``size="paper"``: the published configs and the
paper-size in-domain model (``configs/indomain.yaml``).

:func:`table_overrides` makes a table small by overrides only: ``units`` units of its work (a
batched plan per method, two videos per method and set, 8 agent steps of TD-MPC, one setting of the
discrimination grid) at the stacks' own size (``paper``) or at 8x8 latents in float32 (``tiny``).
"""

from __future__ import annotations

import pathlib
import shutil

from a2a_jax.config import load_config

SIZES = ("tiny", "paper")
FAMILIES = ("planning", "supervision", "fvd", "discrimination")
VERBS = {"planning": "eval-plan", "supervision": "supervise", "fvd": "fvd", "discrimination": "discriminate"}
PROMPT_TASKS = ("door-close", "door-open", "dmc-humanoid-walk", "dmc-dog-walk")  # the tables' in-domain prompts


def _indomain_overrides(root: pathlib.Path, size: str) -> tuple[str, list[str]]:
    run = [f"out_dir={root / 'runs/indomain'}", "steps=1", "sample_every=0", "log_every=1"]
    if size == "tiny":
        return "indomain_tiny", [*run, "model.frames=8", "model.latent_size=8"]
    return "indomain", [*run, "precision=bfloat16", "batch_size=1", "microbatches=1",
                        "data.synthetic_clips=2"]


def build_public_layout(root: str | pathlib.Path, *, size: str = "tiny") -> pathlib.Path:
    """Writes the folder of the module docstring under ``root`` and returns it."""
    import numpy as np

    from a2a_jax.data.collect import CollectConfig, PolicySpec, collect
    from a2a_jax.data.latents import LatentClips, save_latent_cache
    from a2a_jax.planning.codec import standin_text
    from a2a_jax.planning.train_idm import IDMTrainConfig, train_idm
    from a2a_jax.prompts import prompts_for
    from a2a_jax.train.indomain import IndomainTrainConfig, train
    from ports.render import RenderConfig
    from ports.tiny_checkpoints import build_paper_checkpoints

    if size not in SIZES:
        raise ValueError(f"size must be one of {SIZES}, got {size!r}")
    root = pathlib.Path(root)
    build_paper_checkpoints(root / "checkpoints", vae_factor=8, size=size)  # SD's factor
    config, overrides = _indomain_overrides(root, size)
    train(load_config(IndomainTrainConfig, config, overrides))
    shutil.copytree(root / "runs/indomain", root / "runs/indomain_suboptimal")
    shutil.copytree(root / "checkpoints/animatediff-motion-adapter-v1-5-3", root / "runs/finetune/motion_adapter")
    (root / "runs/dreambooth/lora").mkdir(parents=True)
    shutil.copy(root / "checkpoints/animatediff-motion-lora-v1-5-3/diffusion_pytorch_model.safetensors",
                root / "runs/dreambooth/lora/pytorch_lora_weights.safetensors")

    demos = root / "outputs/demos/fvd"
    collect(CollectConfig(out=str(demos), tasks=("door-close", "drawer-close"), policies=(PolicySpec("expert", 1.0, 1),),
                          batch_size=1, max_steps=150, render=RenderConfig(height=64, width=64, fast=True)),
            log=lambda s: None)
    train_idm(load_config(IDMTrainConfig, "idm_tiny", [f"data.path={demos}", f"out_dir={root / 'runs/idm'}", "epochs=1",
                                                        "batch_size=128"]))
    prompts = [prompts_for(t).in_domain for t in PROMPT_TASKS]
    run = load_config(IndomainTrainConfig, root / "runs/indomain/config.yaml")
    text = standin_text(prompts, run.data.synthetic_text_len, run.model.text_dim)  # what the run trained with
    latents = np.zeros((len(prompts), 1, 1, 1, run.model.latent_channels), np.float32)
    save_latent_cache(root / "text.npz", LatentClips(latents, text, tuple(prompts)))
    return root


def table_overrides(family: str, size: str, units: int = 1) -> list[str]:
    """``key=value`` overrides that make a table of ``family`` run ``units`` units at ``size`` from
    the layout (module docstring); the caller adds the table's first task and its output folder."""
    if family not in FAMILIES or size not in SIZES:
        raise ValueError(f"family must be one of {FAMILIES} and size one of {SIZES}, got {family!r}, {size!r}")
    tiny = size == "tiny"
    reward = ["reward.indomain_dir=runs/indomain", "reward.indomain_text=text.npz"]
    if tiny:
        reward += ["reward.large.latent_size=8", "reward.large.dtype=float32", "reward.frames.height=64",
                   "reward.frames.width=64"]
    stack = ["large_overrides.latent_size=8", "large_overrides.dtype=float32"] if tiny else []
    if family == "planning":  # a unit: one batched plan per method (tiny: 1 env, paper: the table's 15)
        small = ["seeds=[0]", "rollouts=1", "sampler.num_steps=2", "render.height=64", "render.width=64",
                 "render.fast=true"] if tiny else ["physics.backend=mujoco"]  # the video models are timed, not MJX
        return [*stack, *small, f"max_steps={units}"]
    if family == "supervision":  # a unit: 8 agent steps with TADPoLe rewards, then 8 updates
        small = ["tdmpc.iterations=1", "tdmpc.num_samples=8", "tdmpc.num_elites=2",
                 "tdmpc.horizon=2", "tdmpc.batch_size=4", "tdmpc.enc_dim=16", "tdmpc.mlp_dim=16",
                 "tdmpc.latent_dim=8", "gif_size=32"] if tiny else []
        return [*reward, *small, "physics.backend=mujoco", "seeds=[1]", "tdmpc.seed_steps=8", "episode_length=8", f"train_steps={8 * units}",
                f"eval_every={8 * units}", "eval_episodes=1", "gif_episodes=1"]
    if family == "fvd":  # a unit: two videos per method and set (an FVD needs two)
        small = ["sampler.num_steps=2", "continued.num_steps=2", "i3d.model.resolution=32", "i3d.model.width_divisor=16",
                 "i3d.model.num_classes=16"] if tiny else []
        return [*stack, *small, "seen_tasks=[door-close]", "unseen_tasks=[drawer-close]", f"videos={2 * units}",
                f"batch_size={2 * units}", "i3d.random_init=true", "i3d.checkpoint=''", f"i3d.batch_size={2 * units}",
                "strip_videos=1"]
    # discrimination, a unit: one (context, stride, noise) setting, repeated `units` times
    return [*reward, "context_windows=[8]", "strides=[4]", "noise_levels=[700]", f"repeats={units}", "video_steps=12"]
