"""Benchmark of policy supervision: TD-MPC plan / update rates, and env steps/s of the whole
``a2a supervise`` loop (plan + env + render + VAE + Video-TADPoLe reward + update), with the
projected wall time of one 700k-step MetaWorld run.

    python bench/bench_tdmpc.py --tiny     # CPU: point mass, tiny TD-MPC, tiny AnimateDiff
    python bench/bench_tdmpc.py            # GPU: door-open (MJX), paper TD-MPC, AnimateDiff size
    python bench/bench_tdmpc.py --skip-tdmpc --rewards ipa --envs 8     # one loop cell

Full size = the paper's MetaWorld TD-MPC (configs/tdmpc_metaworld.yaml: 512 samples, 64 elites,
6 iterations, horizon 5, latent 50, batch 512) and SD 1.5 + motion adapter v1-5-2 (1,312.73M
parameters) with the SD VAE, random weights (no download), 512² frames, context 8 / stride 4.

Tables:

1. TD-MPC alone (obs 39, action 4): ``plan ms`` per batched plan call for N envs, ``update ms``
   per gradient update (PER sampling from a full 700k-row buffer included; 200 updates per jitted
   call, as the loop runs them), and ``plan+update steps/s`` = agent steps per second of the two
   at one update per agent step, next to the published torch figures: TD-MPC2 ~1M steps/day
   before ``torch.compile`` (11.6 steps/s) and ~1.5 h per 1M steps compiled (185 steps/s), RTX 3090.
2. The whole loop (``supervise.train_run``, reward = TADPoLe vanilla / ipa, or ground truth; planning
   at the full horizon 5, no seed phase):
   agent steps/s per round after a warm-up round, and the projected hours of 700k agent steps
   (= 1.4M MetaWorld env steps) including the 35 evaluations of 30 episodes.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import pathlib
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

from a2a_jax.config import load_config  # noqa: E402
from a2a_jax.rl import tdmpc  # noqa: E402
from a2a_jax.rl.supervise import SuperviseConfig, train_run  # noqa: E402
from a2a_jax.tables import markdown_table  # noqa: E402

PAPER_STEPS = 700_000
TORCH_EAGER_STEPS_PER_S = 1e6 / 86400  # TD-MPC2 ~1M steps/day before compile
TORCH_COMPILED_STEPS_PER_S = 1e6 / 5400  # TD-MPC2 ~1.5 h per 1M steps compiled (RTX 3090)


def _block(tree):
    jax.tree.map(lambda x: x.block_until_ready() if hasattr(x, "block_until_ready") else x, tree)


def random_replay(capacity: int, horizon: int, obs_dim: int = 39, action_dim: int = 4, length: int = 200) -> tdmpc.Replay:
    """A replay buffer filled with random 200-step episodes (MetaWorld sizes by default)."""
    replay = tdmpc.init_replay(capacity, obs_dim, action_dim)
    episodes = capacity // length
    rng = np.random.default_rng(0)
    for start in range(0, episodes, 64):
        n = min(64, episodes - start)
        replay = tdmpc.add_episodes(replay, jnp.asarray(rng.standard_normal((n, length + 1, obs_dim), np.float32)),
                                    jnp.asarray(rng.uniform(-1, 1, (n, length, action_dim)).astype(np.float32)),
                                    jnp.asarray(rng.uniform(0, 1, (n, length)).astype(np.float32)), horizon=horizon)
    return replay


def time_tdmpc(cfg: tdmpc.TDMPCConfig, n_envs_list, capacity: int, updates_per_call: int, repeats: int):
    told = tdmpc.TOLD(cfg, 39, 4)
    agent = tdmpc.init_agent(told, jax.random.key(0))
    rows = []
    replay = random_replay(capacity, cfg.horizon)
    agent, replay, m = tdmpc.update(told, agent, replay, jax.random.key(1), num_updates=updates_per_call)
    _block(m)
    t = time.perf_counter()
    for i in range(repeats):
        agent, replay, m = tdmpc.update(told, agent, replay, jax.random.key(2 + i), num_updates=updates_per_call)
    _block(m)
    update_s = (time.perf_counter() - t) / (repeats * updates_per_call)
    for n in n_envs_list:
        obs = jnp.zeros((n, 39))
        mean = jnp.zeros((n, cfg.horizon, 4))
        a, mean = tdmpc.plan(told, agent.params, obs, mean, jnp.bool_(False), 10**6, jax.random.key(0),
                             horizon=cfg.horizon, eval_mode=False)
        _block(a)
        t = time.perf_counter()
        for i in range(repeats * 10):
            a, mean = tdmpc.plan(told, agent.params, obs, mean, jnp.bool_(False), 10**6, jax.random.key(i),
                                 horizon=cfg.horizon, eval_mode=False)
        _block(a)
        plan_s = (time.perf_counter() - t) / (repeats * 10)
        steps_per_s = 1.0 / (plan_s / n + update_s)
        rows.append([str(n), f"{plan_s * 1e3:.2f}", f"{update_s * 1e3:.3f}", f"{steps_per_s:.0f}",
                     f"{steps_per_s / TORCH_EAGER_STEPS_PER_S:.1f}x", f"{steps_per_s / TORCH_COMPILED_STEPS_PER_S:.1f}x"])
    header = ["N envs", "plan ms (N envs)", "update ms", "plan+update steps/s", "vs torch eager (11.6/s)",
              "vs torch compiled (185/s)"]
    return markdown_table([header] + rows)


def reward_source(mode: str, tiny: bool, context: int, latent: int, dtype: str):
    """TADPoLe RewardSource over a random-weight AnimateDiff (+ in-domain model for ipa)."""
    import torch

    from a2a_jax.composition import CompositionConfig
    from a2a_jax.rewards.source import RewardSource
    from a2a_jax.rewards.tadpole import composed_reward_model
    from bench.bench_animatediff import make_indomain
    from bench.bench_planning import build_animatediff
    from ports.animatediff import animatediff_score_model, encode_frames

    device = torch.device("cuda" if torch.cuda.is_available() else "cpu")
    ad = build_animatediff(tiny, latent, context, dtype, device)
    large = animatediff_score_model(ad)
    cross = ad.unet.config.cross_attention_dim
    conds = {}

    def large_cond(m):
        if m not in conds:
            g = torch.Generator(device).manual_seed(0)
            conds[m] = {"embeds": torch.randn(2 * m * context, 77, cross, generator=g, device=device).to(ad.dtype)}
        return conds[m]

    small = small_text = None
    if mode == "ipa":
        small, text_dim, _ = make_indomain(tiny, latent, context)
        small_text = jax.random.normal(jax.random.key(0), (1, 77, text_dim))
    model = composed_reward_model(CompositionConfig(mode), small, large, small_text=small_text, large_cond=large_cond)
    return RewardSource(model, lambda frames: encode_frames(ad, np.asarray(frames)[:, None])[:, 0])


def time_loop(cfg: SuperviseConfig, task: str, source, rounds: int) -> tuple[float, float]:
    """(agent steps/s of the updating rounds after the first, seconds of one evaluation after its
    warm-up). Random-action rounds come first, as few as fill the replay buffer with one update
    batch of sub-trajectories (the last of them compiles the update); then ``rounds`` rounds of
    the agent's own actions (the first compiles its planner)."""
    import json

    from a2a_jax.rl.supervise import evaluate, run_parts, sampleable_rows

    per_round, t = cfg.steps_per_round, cfg.tdmpc
    seed_rounds = 1
    while sampleable_rows(cfg, seed_rounds * per_round) < t.batch_size:
        seed_rounds += 1
    cfg = dataclasses.replace(cfg, train_steps=(seed_rounds + rounds) * per_round, ckpt_every=10**6, gif_episodes=0,
                              tdmpc=dataclasses.replace(t, seed_steps=seed_rounds * per_round, horizon_init=t.horizon))
    parts = run_parts(cfg, task, cfg.mesh(), source)
    with tempfile.TemporaryDirectory() as tmp:
        res = train_run(cfg, task, 0, pathlib.Path(tmp) / "run", parts)
        rows = [json.loads(x) for x in (res.run_dir / "metrics.jsonl").read_text().splitlines()][seed_rounds:]
    t = time.perf_counter()
    evaluate(cfg, parts, res.agent.params, jax.random.key(1), cfg.train_steps)  # warm (compiled in the run)
    eval_s = time.perf_counter() - t
    return float(np.mean([r["steps_per_s"] for r in rows[1:]])), eval_s


def main() -> None:
    a2a_jax.setup()  # XLA flags, compile cache, MUJOCO_GL: before JAX's first computation
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--tiny", action="store_true", help="CPU size: point mass, tiny TD-MPC and AnimateDiff")
    p.add_argument("--task", default=None, help="env (default door-open; tiny pointmass)")
    p.add_argument("--envs", default=None, help="N envs of the loop, e.g. 1,8 (default 1,8,32; tiny 4)")
    p.add_argument("--rewards", default=None, help="ground_truth,vanilla,ipa (default all; tiny ground_truth,vanilla)")
    p.add_argument("--rounds", type=int, default=2, help="loop rounds timed (the first is warm-up)")
    p.add_argument("--dtype", default=None, help="AnimateDiff dtype (default float16; tiny float32)")
    p.add_argument("--skip-loop", action="store_true", help="TD-MPC table only")
    p.add_argument("--skip-tdmpc", action="store_true", help="whole-loop table only")
    args = p.parse_args()
    if not args.tiny:
        print(f"devices: {jax.devices()}")
    base = load_config(SuperviseConfig, "tdmpc_tiny" if args.tiny else "tdmpc_metaworld")
    t_cfg = tdmpc.TDMPCConfig() if not args.tiny else base.tdmpc
    if not args.skip_tdmpc:
        print("## TD-MPC plan and update (MetaWorld sizes: obs 39, action 4)\n")
        print(time_tdmpc(t_cfg, [1, 4] if args.tiny else [1, 8, 32, 128], 4_000 if args.tiny else PAPER_STEPS,
                         50 if args.tiny else 200, 2 if args.tiny else 5))
    if args.skip_loop:
        return
    task = args.task or ("pointmass" if args.tiny else "door-open")
    envs = [int(x) for x in (args.envs or ("4" if args.tiny else "1,8,32")).split(",")]
    rewards = (args.rewards or ("ground_truth,vanilla" if args.tiny else "ground_truth,vanilla,ipa")).split(",")
    frame = 16 if args.tiny else 512
    latent = frame // (2 if args.tiny else 8)
    dtype = args.dtype or ("float32" if args.tiny else "float16")
    rows = []
    for reward in rewards:
        source = None if reward == "ground_truth" else reward_source(reward, args.tiny, 8, latent, dtype)
        for n in envs:
            over = dict(n_envs=n, eval_episodes=30 if not args.tiny else 4,
                        reward=dataclasses.replace(base.reward, source="ground_truth" if source is None else "tadpole",
                                                   composition=dataclasses.replace(base.reward.composition, mode=reward)
                                                   if source is not None else base.reward.composition,
                                                   frames=dataclasses.replace(base.reward.frames, height=frame, width=frame)))
            cfg = dataclasses.replace(base, **over)
            rate, eval_s = time_loop(cfg, task, source, args.rounds)
            n_evals = PAPER_STEPS // 20_000
            hours = (PAPER_STEPS / rate + n_evals * eval_s) / 3600
            rows.append([reward, str(n), f"{rate:.1f}", f"{eval_s:.1f}", f"{hours:.2f}"])
            print(f"[bench_tdmpc] {reward} N={n}: {rate:.1f} agent steps/s, eval {eval_s:.1f} s", flush=True)
    print(f"\n## Whole supervision loop on {task} (plan + env x{base.action_repeat} + render {frame}² + VAE + reward + update)\n")
    print(markdown_table([["reward", "N envs", "agent steps/s", "eval s", "h per 700k steps"]] + rows))


if __name__ == "__main__":
    main()
