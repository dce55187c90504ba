"""Videos from an adapted model for video-quality metrics: free-form generation and continued
denoising (paper §4 "Additional Metrics", appendix "Continued Denoising"), batched, for every
adaptation mode through one path: ``composed_eps_fn`` + the DDIM sampler.

* **Free-form generation**: x_T ~ N(0, I), DDIM (``sampler``, official 25 steps), conditioned on
  each clip's task prompt and its real first frame (the in-domain model's ``cond["frame"]``;
  AnimateDiff's SparseCtrl frame 0 when a ControlNet is loaded).
* **Continued denoising**: the real clip's latents are noised to ``t = noise_level`` (paper 700)
  and denoised with ``num_steps`` DDIM steps (paper 10), same conditioning
  (:func:`a2a_jax.diffusion.sampling.continued_denoising`).

Frames: a clip is ``1 + P`` frames, the real first frame then P generated ones (P = the
in-domain model's F; the large model's leading observation frame, when it has one, is dropped
and the real frame put back). ``a2a fvd`` builds the models for each kind's length: free-form 9
frames (the planner's 1 + 8), continued denoising 16 (paper appendix: "a total frame length of
16"), the 8-frame in-domain weights run over 15 frames (:func:`a2a_jax.eval.plan_success.load_method`).

Models come as :class:`a2a_jax.planning.planner.PlanModel` (score model + how to condition it
on a frame latent and task names), loaded by :func:`a2a_jax.eval.plan_success.load_method`.
"""

from __future__ import annotations

import dataclasses
from typing import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from a2a_jax import rng
from a2a_jax.composition import CompositionConfig
from a2a_jax.config import setting
from a2a_jax.diffusion.sampling import SamplerConfig, continued_denoising
from a2a_jax.planning.codec import FrameCodec
from a2a_jax.planning.planner import ComposedVideoModel, PlanModel


@dataclasses.dataclass(frozen=True)
class ContinuedConfig:
    """Continued denoising (paper: noise level 700, 10 DDIM steps, 16-frame videos)."""

    noise_level: int = setting(700, min=0)  # timestep the real video is noised to
    num_steps: int = setting(10, min=1)  # DDIM steps from there
    frames: int = setting(16, min=2)  # per video (a2a fvd): the real first frame + 15 denoised


class VideoGenerator(ComposedVideoModel):
    """One adaptation method's free-form and continued-denoising videos (uint8, batched)."""

    def __init__(self, composition: CompositionConfig, small: PlanModel | None, large: PlanModel | None,
                 codec: FrameCodec, sampler: SamplerConfig, continued: ContinuedConfig = ContinuedConfig()):
        super().__init__(composition, small, large, codec, sampler)
        s, c = sampler, continued
        cont = lambda x0, cond, key: continued_denoising(
            self.eps_fn, self.schedule, x0, cond, key=key, noise_level=c.noise_level, num_steps=c.num_steps,
            eta=s.eta, jit=self.jittable)
        self._free = self.compiled(self.sample)
        self._cont = self.compiled(cont)

    @property
    def clip_frames(self) -> int:
        """1 + P: the real first frame and the P generated frames of every output video."""
        return 1 + self.frames - self.lead

    def _check(self, frames: np.ndarray, tasks: Sequence[str]) -> None:
        self.check_frames(*frames.shape[-3:-1])
        if len(tasks) != len(frames):
            raise ValueError(f"{len(frames)} videos but {len(tasks)} task names")

    def _video(self, first: np.ndarray, latents: jax.Array) -> np.ndarray:
        """Real first frames (B, H, W, 3) + decoded generated latents (minus leading frames)."""
        gen = np.asarray(self.codec.decode(latents[:, self.lead:]))
        return np.concatenate([first[:, None], gen], axis=1)

    def free_form(self, first_frames: np.ndarray, tasks: Sequence[str], key: jax.Array) -> np.ndarray:
        """uint8 first frames (B, H, W, 3) + task names -> uint8 videos (B, 1 + P, H, W, 3) from pure noise."""
        first_frames = np.asarray(first_frames)
        self._check(first_frames, tasks)
        latent = self.codec.encode(jnp.asarray(first_frames)[:, None])[:, 0]
        x_T = rng.normal(key, (len(first_frames), self.frames, *self.latent_hw, latent.shape[-1]), jnp.float32)
        return self._video(first_frames, self._free(x_T, self.cond(latent, tasks), jax.random.fold_in(key, 1)))

    def continued(self, clips: np.ndarray, tasks: Sequence[str], key: jax.Array) -> tuple[np.ndarray, np.ndarray]:
        """uint8 real clips (B, 1 + P, H, W, 3) -> ``(denoised, noised)`` uint8 videos of the same shape
        (frame 0 is the real first frame in both; ``noised`` is the decoded x_t the sampler starts from)."""
        clips = np.asarray(clips)
        self._check(clips, tasks)
        if clips.ndim != 5 or clips.shape[1] != self.clip_frames:
            raise ValueError(f"clips must be (B, {self.clip_frames}, H, W, 3) (1 real + {self.clip_frames - 1} "
                             f"frames), got {clips.shape}")
        latents = self.codec.encode(jnp.asarray(clips))
        x0 = latents[:, 1 - self.lead:]  # the state's frames: with a leading frame it is the observation's slot
        denoised, noised = self._cont(x0, self.cond(latents[:, 0], tasks), key)
        return self._video(clips[:, 0], denoised), self._video(clips[:, 0], noised)
