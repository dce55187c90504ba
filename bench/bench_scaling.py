"""Scaling over the devices of one host (weak scaling: a fixed share per device) of every batched
piece of work, at 1, 2, 4, ... devices, with the efficiency of each added device. Prints a table.

    XLA_FLAGS=--xla_force_host_platform_device_count=4 python bench/bench_scaling.py   # CPU, fake devices
    python bench/bench_scaling.py --devices 1,2,4,8 --paper                            # a multi-GPU host

Work (``--work``, default all):

* ``env``: batched MJX MetaWorld expert rollout, env steps/s (``--envs-per-device``);
* ``train``: data-parallel in-domain training, clips/s (``--clips-per-device``);
* ``plan``: closed-loop visual planning, plans/s (one plan per env), ``--plans-per-device`` envs per
  device; ``plan-indomain`` the in-domain model alone (JAX, jitted over the split envs),
  ``plan-ipa`` inverse probabilistic adaptation (AnimateDiff as one torch replica per device, fed
  over DLPack, + the in-domain model), with the VAE codec per device;
* ``reward``: Video-TADPoLe rewards of ``--episodes-per-device`` episodes per device, scored
  episode steps/s; ``reward-indomain`` (JAX), ``reward-vanilla`` (AnimateDiff replicas);
* ``tdmpc-plan``: TD-MPC planning (MPPI), planned env steps/s of ``--tdmpc-envs-per-device``;
* ``tdmpc-update``: TD-MPC updates with the batch split over devices (``--tdmpc-batch-per-device``
  each) and the agent replicated, sampled sub-trajectories/s.

Default sizes are tiny (CPU); ``--paper`` takes the paper's: in-domain model of configs/indomain.yaml
(64² latents, 8 frames), AnimateDiff SD 1.5 + motion adapter v1-5-2 configs (random weights, SD VAE,
bf16), 25 DDIM steps, TD-MPC of configs/tdmpc_metaworld.yaml. Fake CPU devices share the same
cores, so CPU numbers only prove the code runs sharded.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import os
import sys
import tempfile
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
import a2a_jax  # noqa: E402
from a2a_jax import share_accelerator_with_torch  # noqa: E402

share_accelerator_with_torch()  # before JAX starts: torch shares the GPU

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from timing import seconds_per_call  # noqa: E402

from a2a_jax.composition import CompositionConfig, sharded_score_model  # noqa: E402
from a2a_jax.config import load_config  # noqa: E402
from a2a_jax.data.latents import synthetic_clips  # noqa: E402
from a2a_jax.diffusion.sampling import SamplerConfig  # noqa: E402
from a2a_jax.envs.metaworld.env import make_env  # noqa: E402
from a2a_jax.envs.metaworld.rollout import expert_policy, rollout  # noqa: E402
from a2a_jax.parallel import device_mesh, local_devices, replicate, shard_batch  # noqa: E402
from a2a_jax.planning.codec import animatediff_codec, sharded_codec, standin_codec  # noqa: E402
from a2a_jax.planning.planner import PlanModel, VideoPlanner, sharded_plan_model  # noqa: E402
from a2a_jax.rewards.tadpole import TadpoleConfig, composed_reward_model, episode_rewards  # noqa: E402
from a2a_jax.rl import tdmpc  # noqa: E402
from a2a_jax.rl.supervise import SuperviseConfig  # noqa: E402
from a2a_jax.tables import markdown_table  # noqa: E402
from a2a_jax.train.indomain import IndomainTrainConfig, train  # noqa: E402
from bench.bench_animatediff import make_indomain  # noqa: E402
from bench.bench_tdmpc import random_replay  # noqa: E402

WORK = ("env", "train", "plan-indomain", "plan-ipa", "reward-indomain", "reward-vanilla", "tdmpc-plan", "tdmpc-update")


@dataclasses.dataclass(frozen=True)
class Sizes:
    latent: int  # latent side
    frames: int  # planned frames (AnimateDiff: + 1 leading observation frame)
    ddim: int
    episode: int  # TADPoLe episode length (agent steps)
    dtype: str  # AnimateDiff dtype
    tdmpc: tdmpc.TDMPCConfig


def sizes(paper: bool) -> Sizes:
    if paper:
        return Sizes(64, 8, 25, 50, "bfloat16", load_config(SuperviseConfig, "tdmpc_metaworld").tdmpc)
    return Sizes(8, 3, 2, 12, "float32", load_config(SuperviseConfig, "tdmpc_tiny").tdmpc)


# ------------------------------------------------------------------------------ env, training


def env_rate(task: str, devices: int, n_envs: int, steps: int) -> float:
    """Env steps/s of the expert rollout with ``n_envs`` split over ``devices``."""
    env = make_env(task)
    state = shard_batch(env.reset(jax.random.PRNGKey(0), n_envs), device_mesh(devices))
    return n_envs * steps / seconds_per_call(lambda: rollout(env, expert_policy(task), state, steps), 1)


def train_rate(config: str, devices: int, batch: int, steps: int) -> float:
    """Training clips/s of the in-domain model, batch ``batch`` split over ``devices``."""
    with tempfile.TemporaryDirectory() as out:
        overrides = [f"devices={devices}", f"batch_size={batch}", f"steps={steps}", f"ckpt_every={steps}",
                     "sample_every=0", f"log_every={steps}", f"out_dir={out}"]
        cfg = load_config(IndomainTrainConfig, config, overrides)
        data = synthetic_clips(max(batch, 8), cfg.model.frames, cfg.model.latent_size, 4, cfg.model.text_dim)
        train(load_config(IndomainTrainConfig, config, overrides[:-1] + [f"out_dir={out}/warm", "steps=2"]), data)
        t0 = time.perf_counter()
        train(cfg, data)
        return batch * steps / (time.perf_counter() - t0)


# ------------------------------------------------------------------------- models per device


def animatediff_replicas(mesh, s: Sizes, paper: bool, frames: int) -> list:
    """A random-weight AnimateDiff (+ VAE) per local device of ``mesh``, one per distinct torch device."""
    from bench.bench_planning import build_animatediff
    from ports.animatediff import replica_devices

    devices = replica_devices(mesh)
    built = {d: build_animatediff(not paper, s.latent, frames, s.dtype, d) for d in dict.fromkeys(devices)}
    return [built[d] for d in devices]


def embeds_cond(ad):
    """``cond(rows) -> {"embeds"}``: random text embeddings for ``rows`` videos on ``ad``'s device (cached)."""
    import torch

    cache = {}

    def cond(rows: int):
        if rows not in cache:
            g = torch.Generator(ad.device).manual_seed(0)
            cache[rows] = {"embeds": torch.randn(2 * rows * ad.cfg.num_frames, 77, ad.unet.config.cross_attention_dim,
                                                 generator=g, device=ad.device).to(ad.dtype)}
        return cache[rows]

    return cond


indomain_model = functools.cache(make_indomain)  # (score model, text dim, parameters), random init once per size


def indomain_plan_model(s: Sizes, paper: bool) -> PlanModel:
    score, text_dim, _ = indomain_model(not paper, s.latent, s.frames)
    text = jax.random.normal(jax.random.key(1), (1, 77, text_dim))
    return PlanModel(score, lambda latent, tasks: {"frame": latent, "text": jnp.broadcast_to(text, (len(tasks),) + text.shape[1:])})


# -------------------------------------------------------------------------------- planning


def plan_rate(mode: str, devices: int, n_envs: int, s: Sizes, paper: bool, repeats: int) -> float:
    """Plans/s of ``VideoPlanner`` (``mode`` indomain or ipa) for ``n_envs`` envs split over ``devices``."""
    mesh = device_mesh(devices)
    small = indomain_plan_model(s, paper)
    large, codec = None, standin_codec()
    if mode == "ipa":
        ads = animatediff_replicas(mesh, s, paper, s.frames + 1)
        conds = [embeds_cond(ad) for ad in ads]
        from ports.animatediff import animatediff_score_model

        large = sharded_plan_model([PlanModel(animatediff_score_model(ad), lambda lat, tasks, c=c: c(len(tasks)), 1)
                                    for ad, c in zip(ads, conds)], mesh)
        codec = sharded_codec([animatediff_codec(ad) for ad in ads], mesh)
    planner = VideoPlanner(CompositionConfig(mode), small, large, codec, SamplerConfig(num_steps=s.ddim, guidance=None),
                           ["bench"] * n_envs, mesh)
    px = s.latent * codec.factor
    frames = np.random.default_rng(0).integers(0, 256, (n_envs, px, px, 3), dtype=np.uint8)
    return n_envs / seconds_per_call(lambda: planner.plan(None, frames, jax.random.key(0)), repeats)


# --------------------------------------------------------------------------------- rewards


def reward_rate(mode: str, devices: int, n_episodes: int, s: Sizes, paper: bool, repeats: int) -> float:
    """Scored episode steps/s of Video-TADPoLe (``mode`` indomain or vanilla), episodes split over ``devices``."""
    mesh = device_mesh(devices)
    context = s.frames
    if mode == "indomain":
        small = indomain_plan_model(s, paper).score
        text = jax.random.normal(jax.random.key(2), (1, 77, indomain_model(not paper, s.latent, s.frames)[1]))
        model = composed_reward_model(CompositionConfig("indomain"), small, None, small_text=text)
    else:
        ads = animatediff_replicas(mesh, s, paper, context)
        from ports.animatediff import animatediff_score_model

        conds = [embeds_cond(ad) for ad in ads]
        large = sharded_score_model([animatediff_score_model(ad) for ad in ads], mesh)
        model = composed_reward_model(CompositionConfig("vanilla"), None, large,
                                      large_cond=lambda m: tuple(c(m // devices) for c in conds))
    cfg = TadpoleConfig(context_window=context, stride=max(1, context // 2), noise_level=700)
    latents = jax.random.normal(jax.random.key(3), (n_episodes, s.episode + 1, s.latent, s.latent, 4))
    latents, success = shard_batch((latents, jnp.zeros((n_episodes, s.episode))), mesh)
    fn = lambda: episode_rewards(model, cfg, latents, success, jax.random.key(4), mesh)
    return n_episodes * s.episode / seconds_per_call(fn, repeats)


# ---------------------------------------------------------------------------------- TD-MPC


def tdmpc_plan_rate(cfg: tdmpc.TDMPCConfig, devices: int, n_envs: int, repeats: int) -> float:
    """Planned env steps/s (MetaWorld sizes: obs 39, action 4), envs split over ``devices``."""
    mesh = device_mesh(devices)
    told = tdmpc.TOLD(cfg, 39, 4)
    params = replicate(tdmpc.init_agent(told, jax.random.key(0)).params, mesh)
    obs, mean = shard_batch((jnp.zeros((n_envs, 39)), jnp.zeros((n_envs, cfg.horizon, 4))), mesh)
    fn = lambda: tdmpc.plan(told, params, obs, mean, jnp.bool_(False), 10**6, jax.random.key(1), horizon=cfg.horizon,
                            eval_mode=False)
    return n_envs / seconds_per_call(fn, repeats)


def tdmpc_update_rate(cfg: tdmpc.TDMPCConfig, devices: int, batch: int, updates: int, repeats: int) -> float:
    """Sampled sub-trajectories/s of TD-MPC updates with a ``batch`` split over ``devices``."""
    mesh = device_mesh(devices)
    cfg = dataclasses.replace(cfg, batch_size=batch)
    told = tdmpc.TOLD(cfg, 39, 4)
    state = {"agent": tdmpc.init_agent(told, jax.random.key(0)), "replay": random_replay(max(20_000, 4 * batch), cfg.horizon)}
    state = replicate(state, mesh)

    def step():
        state["agent"], state["replay"], m = tdmpc.update(told, state["agent"], state["replay"], jax.random.key(1),
                                                          num_updates=updates, mesh=mesh)
        return m

    return batch * updates / seconds_per_call(step, repeats)


# ------------------------------------------------------------------------------------ main


def main() -> None:
    a2a_jax.setup()  # XLA flags, compile cache, MUJOCO_GL: before JAX's first computation
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--devices", default=None, help="device counts (default 1, 2, ... up to all)")
    p.add_argument("--work", default=",".join(WORK), help=f"comma list from {WORK}")
    p.add_argument("--paper", action="store_true", help="paper-size models (see the module docstring)")
    p.add_argument("--task", default="drawer-open")
    p.add_argument("--envs-per-device", type=int, default=2)
    p.add_argument("--env-steps", type=int, default=5)
    p.add_argument("--clips-per-device", type=int, default=2)
    p.add_argument("--train-steps", type=int, default=5)
    p.add_argument("--plans-per-device", type=int, default=None, help="default 1 (paper 4)")
    p.add_argument("--episodes-per-device", type=int, default=None, help="default 1 (paper 4)")
    p.add_argument("--tdmpc-envs-per-device", type=int, default=None, help="default 4 (paper 32)")
    p.add_argument("--tdmpc-batch-per-device", type=int, default=None, help="default 16 (paper 512)")
    p.add_argument("--tdmpc-updates", type=int, default=10, help="updates per jitted call")
    p.add_argument("--repeats", type=int, default=None, help="timed calls per cell (default 2; paper 3)")
    args = p.parse_args()
    counts = [int(x) for x in args.devices.split(",")] if args.devices else [
        n for n in (1, 2, 4, 8, 16) if n <= len(jax.devices())]
    work = args.work.split(",")
    unknown = sorted(set(work) - set(WORK))
    if unknown:
        raise SystemExit(f"unknown --work {unknown}; choose from {WORK}")
    paper = args.paper
    s = sizes(paper)
    pick = lambda value, tiny, full: value if value is not None else (full if paper else tiny)
    plans, episodes = pick(args.plans_per_device, 1, 4), pick(args.episodes_per_device, 1, 4)
    td_envs, td_batch = pick(args.tdmpc_envs_per_device, 4, 32), pick(args.tdmpc_batch_per_device, 16, 512)
    repeats = pick(args.repeats, 2, 3)
    config = "indomain" if paper else "indomain_tiny"
    cells = {
        "env": (f"MJX {args.task} env steps", "env steps/s", args.envs_per_device,
                lambda n: env_rate(args.task, n, n * args.envs_per_device, args.env_steps)),
        "train": (f"{config} training", "clips/s", args.clips_per_device,
                  lambda n: train_rate(config, n, n * args.clips_per_device, args.train_steps)),
        "plan-indomain": (f"planning, in-domain ({s.latent}² latents, {s.ddim} DDIM)", "plans/s", plans,
                          lambda n: plan_rate("indomain", n, n * plans, s, paper, repeats)),
        "plan-ipa": (f"planning, IPA (AnimateDiff replicas, {s.ddim} DDIM)", "plans/s", plans,
                     lambda n: plan_rate("ipa", n, n * plans, s, paper, repeats)),
        "reward-indomain": (f"TADPoLe in-domain ({s.episode}-step episodes)", "steps/s", episodes,
                            lambda n: reward_rate("indomain", n, n * episodes, s, paper, repeats)),
        "reward-vanilla": (f"TADPoLe vanilla (AnimateDiff replicas, {s.episode}-step episodes)", "steps/s", episodes,
                           lambda n: reward_rate("vanilla", n, n * episodes, s, paper, repeats)),
        "tdmpc-plan": ("TD-MPC planning", "env steps/s", td_envs,
                       lambda n: tdmpc_plan_rate(s.tdmpc, n, n * td_envs, repeats)),
        "tdmpc-update": (f"TD-MPC updates (x{args.tdmpc_updates} per call)", "samples/s", td_batch,
                         lambda n: tdmpc_update_rate(s.tdmpc, n, n * td_batch, args.tdmpc_updates, repeats)),
    }
    rows = [("work", "devices", "per device", "throughput", "efficiency vs 1 device")]
    for name in work:
        title, unit, per_device, rate = cells[name]
        base = None
        for n in counts:
            r = rate(n)
            base = base or r
            rows.append((title, str(n), str(per_device), f"{r:,.1f} {unit}", f"{r / (n * base):.0%}"))
            print(rows[-1], flush=True)
    print(f"\ndevice: {jax.devices()[0].device_kind} x {len(jax.devices())} ({len(local_devices(device_mesh()))} local)")
    print(markdown_table(rows))


if __name__ == "__main__":
    main()
