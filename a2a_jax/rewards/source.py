"""Where a policy's rewards come from (``a2a supervise``, ``a2a discriminate``): the env's ground
truth, or Video-TADPoLe rewards of a video model in any adaptation mode, loaded here
(:func:`reward_source_from_config`) with the frames it scores (:class:`FrameConfig`).

Prior strength γ of the reward (``reward.composition.prior_strength`` null): the official
supervision runs' values (brown-palm/adapt2act README, ``src/vidtadpole_train_probadap.py`` /
``_lcm_probadap.py``: ``prior_strength``), which differ from planning's (0.1 PA / 0.5 IPA, the
:mod:`a2a_jax.composition` defaults): 0.1 for PA and IPA with AnimateDiff, 0.1 PA / 0.2 IPA with
AnimateLCM (a large model with ``lcm_lora``).
"""

from __future__ import annotations

import dataclasses
import pathlib
from typing import Any, Callable

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh

from a2a_jax.composition import CompositionConfig
from a2a_jax.config import ConfigError, setting
from a2a_jax.parallel import device_mesh, map_shards
from a2a_jax.pretrained import AnimateDiffConfig
from a2a_jax.rewards.tadpole import RewardModel, TadpoleConfig

REWARD_SOURCES = ("ground_truth", "tadpole")
# γ of the reward per (large model family, mode), the official supervision runs
REWARD_PRIOR_STRENGTH = {("animatediff", "pa"): 0.1, ("animatediff", "ipa"): 0.1,
                         ("animatelcm", "pa"): 0.1, ("animatelcm", "ipa"): 0.2}


@dataclasses.dataclass(frozen=True)
class FrameConfig:
    """Frames the video model scores (official: 512² renders, corner2 moved, for MetaWorld).
    ``camera=""``: the env's own view (DMC: camera 0, natural look), at height x width too (the
    paper's: 480 px humanoid, 512 px dog)."""

    height: int = setting(512, min=1)  # frame height (px)
    width: int = setting(512, min=1)  # frame width (px)
    camera: str = "corner2"  # camera name ("": the env's own view, at height x width)


@dataclasses.dataclass(frozen=True)
class RewardConfig:
    source: str = setting("ground_truth", choices=REWARD_SOURCES)  # "ground_truth" | "tadpole"
    tadpole: TadpoleConfig = TadpoleConfig()
    composition: CompositionConfig = CompositionConfig("vanilla")  # prior_strength null: REWARD_PRIOR_STRENGTH
    indomain_dir: str = ""  # `a2a train-indomain` run (modes indomain / pa / ipa)
    indomain_text: str = ""  # .npz (prompts, text_emb) holding the in-domain prompt; "" = the run's cache
    # the large model: its fields over the AnimateDiff stack, or one name (animatelcm, paper/large/finetuned,
    # a YAML file: a2a_jax.pretrained.resolve_large); its controlnet is not used (the official reward calls the UNet alone)
    large: AnimateDiffConfig = AnimateDiffConfig()
    prompt: str = ""  # AnimateDiff prompt; "" = the prompt table's (configs/prompts.yaml)
    frames: FrameConfig = FrameConfig()

    def __post_init__(self):
        if self.source not in REWARD_SOURCES:
            raise ConfigError(f"unknown reward source {self.source!r}; expected one of {REWARD_SOURCES}")
        if not isinstance(self.large, AnimateDiffConfig):
            raise TypeError(f"RewardConfig.large must be an a2a_jax.pretrained.AnimateDiffConfig, got {self.large!r}")

    @property
    def method(self) -> str:
        return "ground_truth" if self.source == "ground_truth" else self.composition.mode

    @property
    def large_family(self) -> str:
        return "animatelcm" if self.large.lcm_lora else "animatediff"


def reward_composition(cfg: RewardConfig) -> CompositionConfig:
    """``cfg.composition`` with the reward's default γ (:data:`REWARD_PRIOR_STRENGTH`) when it sets none."""
    comp = cfg.composition
    default = REWARD_PRIOR_STRENGTH.get((cfg.large_family, comp.mode))
    if comp.prior_strength is not None or default is None:
        return comp
    return dataclasses.replace(comp, prior_strength=default)


@dataclasses.dataclass(frozen=True)
class RewardSource:
    """What a TADPoLe run needs besides the env: the (composed) model and the frame encoder
    ``encode(frames uint8 (B, H, W, 3)) -> latents (B, h, w, 4)`` (built for the run's devices:
    :func:`reward_source_from_config` takes the mesh)."""

    model: RewardModel
    encode: Callable[[np.ndarray], jax.Array]


def frame_render_config(f: FrameConfig, env):
    """ports.render.RenderConfig of the scored frames of ``env``: ``camera`` (corner2 moved as the
    official code), or for ``camera=""`` the env's own view, at height x width."""
    from ports.render import RenderConfig

    view = RenderConfig(camera=f.camera) if f.camera else env.default_render_config()
    return dataclasses.replace(view, height=f.height, width=f.width)


def indomain_text_embedding(path: str, prompt: str) -> jax.Array:
    """(1, L, D) text embedding of ``prompt`` from a latent-cache-format ``.npz`` (prompts, text_emb)."""
    from a2a_jax.data.latents import load_latent_cache

    bank = load_latent_cache(path)
    if prompt not in bank.prompts:
        raise ConfigError(f"prompt {prompt!r} has no text embedding in {path}; it has {sorted(set(bank.prompts))}")
    return jnp.asarray(bank.text[bank.prompts.index(prompt)][None])


def reward_source_from_config(cfg: RewardConfig, task: str, mesh: Mesh | None = None) -> RewardSource:
    """Loads the model(s) of ``cfg.composition``: the in-domain run (``indomain_dir``; its prompt's
    text embedding from ``indomain_text``, default the run's training cache) and AnimateDiff /
    AnimateLCM (``large``; ``num_frames`` = the context
    window) as one torch replica per device of ``mesh`` (default: one device). The SD VAE of the
    large model encodes frames (posterior mean), each device's frames by its replica; in-domain-only
    runs load it from ``large`` too (the in-domain model lives on SD latents)."""
    from a2a_jax.checkpoints import load_run
    from a2a_jax.composition import indomain_score_model, sharded_score_model
    from a2a_jax.diffusion.schedule import schedule_from_config
    from a2a_jax.prompts import prompts_for
    from a2a_jax.rewards.tadpole import composed_reward_model
    from a2a_jax.train.indomain import INDOMAIN_RUN
    from ports import animatediff as ad_port

    comp, n = reward_composition(cfg), cfg.tadpole.context_window
    prompts = prompts_for(task)
    small = small_text = None
    if comp.uses_small:
        if not cfg.indomain_dir:
            raise ConfigError(f"composition mode {comp.mode!r} needs reward.indomain_dir (an a2a train-indomain run)")
        run = load_run(cfg.indomain_dir, INDOMAIN_RUN)
        icfg = run.config
        small = indomain_score_model(run.model, run.state.params,  # official: the online weights
                                     schedule_from_config(icfg.schedule))
        small_text = indomain_text_embedding(cfg.indomain_text or icfg.data.path, prompts.in_domain)
    mesh = mesh if mesh is not None else device_mesh(1)
    # the official reward code calls the UNet alone (no SparseCtrl frame): the stack without its controlnet
    large_cfg = dataclasses.replace(cfg.large, num_frames=n, controlnet="")
    if not pathlib.Path(large_cfg.base).is_dir():
        raise ConfigError(f"TADPoLe rewards need reward.large.base: {large_cfg.base!r} does not exist (the SD 1.5 / "
                          "AnimateDiff folder, its VAE encodes frames; `a2a weights` lists the paper's checkpoints)")
    ads = ad_port.load_animatediff_replicas(large_cfg, mesh)
    large = sharded_score_model([ad_port.animatediff_score_model(ad) for ad in ads], mesh) if comp.uses_large else None
    prompt = cfg.prompt or (prompts.dreambooth if comp.mode == "dreambooth" else prompts.animatediff)
    conds: dict[tuple[int, int], Any] = {}

    def replica_cond(ad, rows: int):
        if (id(ad), rows) not in conds:
            conds[id(ad), rows] = ad_port.animatediff_cond(ad, [prompt] * rows)
        return conds[id(ad), rows]

    def large_cond(m: int):  # m windows split over the mesh: each replica's cond for its rows
        return tuple(replica_cond(ad, m // mesh.devices.size) for ad in ads)

    def encode(frames):
        return map_shards(lambda i, f: ad_port.encode_frames(ads[i], f[:, None])[:, 0], mesh, np.asarray(frames))

    model = composed_reward_model(comp, small, large, small_text=small_text, large_cond=large_cond)
    return RewardSource(model, encode)


