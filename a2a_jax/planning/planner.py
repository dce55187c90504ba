"""UniPi-style closed-loop visual planning (paper §3.2.1), batched over environments.

For all B envs at once: render the current frame, encode it, sample a video plan with the
composed score (any adaptation mode, :mod:`a2a_jax.composition`) through DDIM (official: 25
steps, 8 planned frames; AnimateLCM: the LCM sampler), decode, let the inverse dynamics model
turn (current frame, planned frame 1), then consecutive planned frames, into the actions of the
next ``actions_per_plan`` agent steps (official ``plan_count``: 1), execute them, replan; until
every env has succeeded or ``max_steps`` (the official loop, one env at a time, stops each rollout at its success; here
a finished env keeps stepping with the batch and its first success is what counts).

Devices: the B envs are split over the devices of ``mesh`` (:mod:`a2a_jax.parallel`; default
one device): the env state, frames, latents and DDIM state are batch-sharded, a JAX score
model runs jitted over them (GSPMD: same result as one device), a torch model runs as one
replica per device (:func:`sharded_plan_model`), each fed its device's envs over DLPack.

Planners share one signature, ``plan(state, frames uint8 (B, H, W, 3), key) -> uint8
(B, P, H, W, 3)``:

* :class:`VideoPlanner`: the diffusion planner (one batched sampler call per plan; jitted
  whole when both models are JAX, otherwise the DDIM loop runs in Python around the torch model);
* :class:`OraclePlanner`: the task's scripted expert stepped from a copy of the state and
  rendered: the plan a perfect video model would draw. With it the loop measures only the
  inverse dynamics model and the wiring.
"""

from __future__ import annotations

import copy
import dataclasses
from typing import Any, Callable, Sequence

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh

from a2a_jax import rng
from a2a_jax.composition import CompositionConfig, ScoreModel, composed_eps_fn, composed_frames, sharded_score_model
from a2a_jax.config import ConfigError
from a2a_jax.diffusion.sampling import SamplerConfig, sample
from a2a_jax.envs.base import first_env
from a2a_jax.envs.metaworld.experts import expert_action
from a2a_jax.parallel import check_divisible, device_mesh, device_rows, per_device, shard_batch
from a2a_jax.planning.codec import FrameCodec
from ports.render import RenderConfig


@dataclasses.dataclass(frozen=True, eq=False)
class PlanModel:
    """A score model plus how to condition it: ``cond(frame_latent (B, h, w, 4), tasks (B,)) -> cond``.
    ``leading_frames``: how many leading frames of its samples regenerate the observation (the
    official AnimateDiff + SparseCtrl planner: 1 of 9); plans drop them."""

    score: ScoreModel
    cond: Callable[[jax.Array, Sequence[str]], Any]
    leading_frames: int = 0


def sharded_plan_model(replicas: Sequence[PlanModel], mesh: Mesh) -> PlanModel:
    """A PlanModel made of one replica per local device of ``mesh`` (a torch model, each replica
    on its device's torch device): device i's envs are conditioned and scored by ``replicas[i]``."""
    score = sharded_score_model([r.score for r in replicas], mesh)

    def cond(frame_latent, tasks):
        rows = device_rows(mesh, len(tasks))
        return tuple(per_device(lambda i, lat: replicas[i].cond(lat, tasks[rows[i]]), mesh, frame_latent))

    return PlanModel(score, cond, replicas[0].leading_frames)


class ComposedVideoModel:
    """The composed score of an adaptation method with what every sampler of it needs: the
    ``eps_fn`` of ``composed_eps_fn(composition, small, large)``, the sampled frame count, the large
    model's leading observation frames, schedule, latent size and frame codec. Planning and
    video generation (:mod:`a2a_jax.eval.generate`) both build on it. ``sampler.guidance`` must be
    None: the composition holds w."""

    def __init__(self, composition: CompositionConfig, small: PlanModel | None, large: PlanModel | None,
                 codec: FrameCodec, sampler: SamplerConfig, mesh: Mesh | None = None):
        if sampler.guidance is not None:
            raise ValueError(f"sampler.guidance must be null (composition.guidance sets w), got {sampler.guidance}")
        small = small if composition.uses_small else None
        large = large if composition.uses_large else None
        self.eps_fn, self.jittable = composed_eps_fn(composition, small and small.score, large and large.score)
        self.frames = composed_frames(composition, small and small.score, large and large.score)
        self.lead = large.leading_frames if large is not None else 0
        if small is not None and large is not None and large.score.num_frames - small.score.num_frames != self.lead:
            raise ValueError(f"large model {large.score.name!r} has {large.score.num_frames} frames with {self.lead} "
                             f"leading observation frame(s), the small one {small.score.num_frames}: they do not align")
        self.composition, self.small, self.large, self.codec, self.sampler = composition, small, large, codec, sampler
        self.mesh = mesh
        self.schedule = (small or large).score.schedule
        self.latent_hw = tuple((large or small).score.latent_hw)

    def compiled(self, fn: Callable) -> Callable:
        """``fn`` jitted whole when every model is JAX; as is (DDIM's Python loop) otherwise."""
        return jax.jit(fn) if self.jittable else fn

    def sample(self, x_T: jax.Array, cond: Any, key: jax.Array | None = None) -> jax.Array:
        """x_0 from x_T (B, frames, h, w, 4) with ``self.sampler`` (DDIM, or LCM: AnimateLCM), noise
        (DDIM's with eta > 0, LCM's re-noising) from ``key`` (default ``key(0)``)."""
        return sample(self.eps_fn, self.schedule, x_T, cond, self.sampler, key=jax.random.key(0) if key is None else key,
                      jit=self.jittable)

    def check_frames(self, H: int, W: int) -> None:
        f = self.codec.factor
        if (H // f, W // f) != self.latent_hw or H % f or W % f:
            raise ValueError(f"frames {H}x{W} do not encode to the models' {self.latent_hw} latents "
                             f"(render at {self.latent_hw[0] * f}x{self.latent_hw[1] * f})")

    def cond(self, frame_latent: jax.Array, tasks: Sequence[str]) -> dict:
        """``{"small": ..., "large": ...}`` for the models in use, from frame latents (B, h, w, 4);
        with a mesh, a JAX model's cond is split over it (a replicated model's is per device already)."""
        cond = {}
        for name, m in (("small", self.small), ("large", self.large)):
            if m is not None:
                c = m.cond(frame_latent, tuple(tasks))
                cond[name] = shard_batch(c, self.mesh) if self.mesh is not None and m.score.jittable else c
        return cond


class VideoPlanner(ComposedVideoModel):
    """Samples plans for the B envs of ``tasks`` with the composed model and DDIM (``sampler``),
    the envs split over ``mesh`` (default: one device; B a multiple of its size)."""

    def __init__(self, composition: CompositionConfig, small: PlanModel | None, large: PlanModel | None,
                 codec: FrameCodec, sampler: SamplerConfig, tasks: Sequence[str], mesh: Mesh | None = None):
        super().__init__(composition, small, large, codec, sampler, mesh if mesh is not None else device_mesh(1))
        self.tasks = tuple(tasks)
        check_divisible(len(self.tasks), self.mesh, "envs")
        self._sample = self.compiled(self.sample)

    def for_tasks(self, tasks: Sequence[str]) -> "VideoPlanner":
        """This planner for the envs of ``tasks``, sharing its compiled sampler (the tasks enter as conditioning)."""
        other = copy.copy(self)
        other.tasks = tuple(tasks)
        check_divisible(len(other.tasks), other.mesh, "envs")
        return other

    @property
    def plan_frames(self) -> int:
        """P: planned frames returned (the large model's leading conditioning frame dropped)."""
        return self.frames - self.lead

    def plan(self, state, frames: np.ndarray, key: jax.Array) -> np.ndarray:
        B, H, W, _ = frames.shape
        self.check_frames(H, W)
        if len(self.tasks) != B:
            raise ValueError(f"planner was built for {len(self.tasks)} envs, got {B} frames")
        latent = self.codec.encode(shard_batch(frames[:, None], self.mesh))[:, 0]
        x_T = rng.normal(key, (B, self.frames, *self.latent_hw, latent.shape[-1]), jnp.float32)
        x_T = shard_batch(x_T, self.mesh)
        x0 = self._sample(x_T, self.cond(latent, self.tasks), jax.random.fold_in(key, 1))[:, self.lead:]  # drop the regenerated observation frame(s)
        return np.asarray(self.codec.decode(x0))


class OraclePlanner:
    """The scripted expert's next frame(s): the expert steps ``horizon`` times from the current
    state (shown the true goal), each state rendered. For wiring tests."""

    def __init__(self, env, task: str, render: RenderConfig, horizon: int = 1, step_fn: Callable | None = None):
        self.env, self.task, self.render, self.horizon = env, task, render, horizon
        self.step_fn = env.step if step_fn is None else step_fn  # the loop's agent step (action repeat)
        self._expert = jax.jit(lambda s: expert_action(task, s.obs, goal=s.task_vars["target_pos"]))

    @property
    def plan_frames(self) -> int:
        return self.horizon

    def plan(self, state, frames: np.ndarray, key: jax.Array) -> np.ndarray:
        out = []
        for _ in range(self.horizon):
            state = self.step_fn(state, self._expert(state))
            out.append(self.env.render(jax.device_get(state), self.render))
        return np.stack(out, axis=1)


@dataclasses.dataclass
class LoopResult:
    """``first_success`` (B,) 1-based env step of first success (agent steps x action repeat), -1
    never; ``steps`` agent steps run;
    ``frames`` uint8 (T+1, K, H, W, 3) achieved and ``plans`` (T, K, P, H, W, 3) planned, for
    the first K = ``record`` envs."""

    first_success: np.ndarray
    steps: int
    frames: np.ndarray
    plans: np.ndarray


def closed_loop(env, planner, idm_fn: Callable, state, key: jax.Array, *, max_steps: int,
                render: RenderConfig, record: int = 0, log: Callable[[str], None] | None = None,
                mesh: Mesh | None = None, step_fn: Callable | None = None, action_repeat: int = 1,
                actions_per_plan: int = 1) -> LoopResult:
    """Runs the closed loop from the batched env ``state`` (see the module docstring), the envs
    split over ``mesh`` (default: the planner's, else one device).

    ``idm_fn(frame, next_frame) -> action (B, A)``. Step ``t`` samples with ``fold_in(key, t)``.
    ``step_fn(state, action) -> state`` executes one agent step (default ``env.step``); with an
    action repeat (official MetaWorld planning: 2) it repeats the action ``action_repeat`` times.
    ``max_steps`` counts agent steps; ``first_success`` env steps (agent steps x ``action_repeat``,
    the unit of the paper's step-count table). ``actions_per_plan`` (the official ``plan_count``,
    1): agent steps taken per plan, action i from the frame pair (i − 1, i) of [observation, plan...].
    """
    step_fn = env.step if step_fn is None else step_fn
    mesh = mesh if mesh is not None else getattr(planner, "mesh", None)
    mesh = mesh if mesh is not None else device_mesh(1)
    state = shard_batch(state, mesh)
    n = state.obs.shape[0]
    first = np.full(n, -1)
    frames = env.render(jax.device_get(state), render)
    achieved, planned = [frames[:record]], []
    if not 1 <= actions_per_plan <= planner.plan_frames:
        raise ConfigError(f"actions_per_plan must be in [1, {planner.plan_frames}] (the frames a plan holds), "
                         f"got {actions_per_plan}; set actions_per_plan<={planner.plan_frames}")
    t = 0
    while t < max_steps and (first < 0).any():
        plan = planner.plan(state, frames, jax.random.fold_in(key, t))
        pairs = np.concatenate([frames[:, None], plan], axis=1)
        n_actions = min(actions_per_plan, max_steps - t)
        for i in range(n_actions):
            action = idm_fn(*shard_batch((pairs[:, i], pairs[:, i + 1]), mesh))
            state = step_fn(state, action)
            t += 1
            host = jax.device_get(state)
            first = np.where(np.asarray(host.success) & (first < 0), t * action_repeat, first)
            if i == n_actions - 1:  # the next plan starts from every env's frame
                frames = env.render(host, render)
            elif record:  # in between only the recorded envs' frames are used
                frames = env.render(first_env(host, record), render)
            achieved.append(frames[:record])
            planned.append(plan[:record])
            if log is not None and (t % 10 == 0 or not (first < 0).any()):
                log(f"step {t}/{max_steps}: {int((first > 0).sum())}/{n} succeeded")
            if not (first < 0).any():
                break
    return LoopResult(first, t, np.stack(achieved), np.stack(planned) if planned else
                      np.zeros((0, record, planner.plan_frames, *frames.shape[1:]), np.uint8))
