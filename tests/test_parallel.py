"""Sharding over devices (a2a_jax.parallel) on 4 fake CPU devices: data-parallel training equals
single-device training, and the state really lives on every device. Fake devices need
``XLA_FLAGS`` before JAX starts, so the multi-device checks run in a fresh interpreter."""

import dataclasses
import os
import subprocess
import sys
import textwrap
import threading

import numpy as np
import pytest

from a2a_jax.parallel import check_divisible, device_mesh, shard_batch

# 4 host devices; their collectives wait up to 10 min for each other (XLA's default, 40 s, aborts the
# process when 4 device threads share 2 busy cores: measured at load ~8, an all-reduce stuck > 40 s)
FOUR_CPU_DEVICES = (" --xla_force_host_platform_device_count=4 --xla_cpu_collective_call_terminate_timeout_seconds=600"
                    " --xla_cpu_collective_call_warn_stuck_timeout_seconds=120")

FOUR_DEVICES = textwrap.dedent(
    """
    import json, sys
    import a2a_jax, jax, numpy as np
    from a2a_jax.config import load_config
    from a2a_jax.parallel import device_mesh, shard_batch
    from a2a_jax.data.latents import synthetic_clips
    from a2a_jax.train.indomain import IndomainTrainConfig, train

    assert len(jax.devices()) == 4, jax.devices()
    out = {}
    base = ["sample_every=0", "log_every=1000", "steps=3", "ckpt_every=3", "batch_size=8"]
    for devices in (1, 4):
        cfg = load_config(IndomainTrainConfig, "indomain_tiny", base + [f"devices={devices}", f"out_dir={sys.argv[1]}/d{devices}"])
        data = synthetic_clips(8, cfg.model.frames, cfg.model.latent_size, 4, cfg.model.text_dim)
        result = train(cfg, data)
        leaf = jax.tree.leaves(result.state.params)[0]
        out[devices] = {"losses": result.losses, "n_devices": len(leaf.sharding.device_set),
                        "params": float(sum(np.abs(np.asarray(p)).sum() for p in jax.tree.leaves(result.state.params)))}
    mesh = device_mesh()
    x = shard_batch(np.arange(8.0).reshape(8, 1), mesh)
    out["shards"] = [s.data.shape[0] for s in x.addressable_shards]
    try:
        shard_batch(np.zeros((6, 1)), mesh)
    except ValueError as e:
        out["indivisible"] = str(e)
    print("RESULT" + json.dumps(out))
    """
)


def test_data_parallel_training_on_four_devices_equals_one_device(tmp_path):
    env = {**os.environ, "XLA_FLAGS": os.environ.get("XLA_FLAGS", "") + FOUR_CPU_DEVICES}
    proc = subprocess.run([sys.executable, "-c", FOUR_DEVICES, str(tmp_path)], env=env, capture_output=True, text=True,
                          timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    import json

    out = json.loads(proc.stdout.split("RESULT", 1)[1])
    one, four = out["1"], out["4"]
    assert one["n_devices"] == 1 and four["n_devices"] == 4
    np.testing.assert_allclose(four["losses"], one["losses"], rtol=1e-4)
    np.testing.assert_allclose(four["params"], one["params"], rtol=1e-5)
    assert out["shards"] == [2, 2, 2, 2]
    assert out["indivisible"] == "batch of 6 does not split over 4 devices; use a multiple of 4"


def test_bad_device_counts_and_batches_are_named():
    with pytest.raises(ValueError, match="devices=99"):
        device_mesh(99)
    mesh = device_mesh(1)
    check_divisible(5, mesh)  # one device takes any batch
    with pytest.raises(ValueError, match=r"sizes \[2, 3\]"):
        shard_batch({"a": np.zeros((2, 1)), "b": np.zeros((3, 1))}, mesh)


# ------------------------------------------------------------------ planning, rewards, TD-MPC sharded
#
# Each ``_four_*`` function runs in a fresh interpreter with 4 fake CPU devices (``run_on_four``),
# asserts there, and returns the measured gaps for the parent to check again and print.

TASKS = ("reach", "door-open", "drawer-close", "window-open")  # one prompt per env: a mix-up of envs shows
EPS_TOL = 1e-3  # AnimateDiff ε, 4 replicas vs one call: float32 rounding of two batchings (derivation in _four_planning)


def run_on_four(name: str, tmp_path) -> dict:
    import json

    env = {**os.environ, "XLA_FLAGS": os.environ.get("XLA_FLAGS", "") + FOUR_CPU_DEVICES}
    code = (f"import json, sys; sys.path.insert(0, {os.path.dirname(__file__)!r}); import test_parallel as t; "
            f"print('RESULT' + json.dumps(t.{name}(sys.argv[1])))")
    proc = subprocess.run([sys.executable, "-c", code, str(tmp_path)], env=env, capture_output=True, text=True, timeout=1200)
    assert proc.returncode == 0, proc.stderr[-4000:]
    out = json.loads(proc.stdout.split("RESULT", 1)[1])
    print(name, out)
    return out


def _tiny_indomain_plan_model(seed: int):
    """A random tiny in-domain UNet (8x8 latents, 3 frames) conditioned on each env's frame and its
    task's stand-in text embedding."""
    import dataclasses

    import jax
    import jax.numpy as jnp

    from a2a_jax.composition import indomain_score_model
    from a2a_jax.config import load_config
    from a2a_jax.diffusion.schedule import make_schedule
    from a2a_jax.models import IndomainUNet, init_params
    from a2a_jax.planning.codec import standin_text
    from a2a_jax.planning.planner import PlanModel
    from a2a_jax.train.indomain import IndomainTrainConfig

    mcfg = dataclasses.replace(load_config(IndomainTrainConfig, "indomain_tiny").model, latent_size=8)
    model = IndomainUNet(mcfg)
    params = init_params(model, jax.random.key(seed), text_len=4)
    cond = lambda latent, tasks: {"frame": latent, "text": jnp.asarray(standin_text(tasks, 4, mcfg.text_dim))}
    return PlanModel(indomain_score_model(model, params, make_schedule()), cond)


def _tiny_animatediff(folder, **overrides):
    from ports.animatediff import AnimateDiffConfig
    from ports.tiny_checkpoints import build_tiny_animatediff

    paths = build_tiny_animatediff(folder, controlnet=True, vae_factor=8)
    return AnimateDiffConfig(**paths, dtype="float32", device="auto", latent_size=8, **overrides)


def _gap(a, b) -> float:
    return float(np.abs(np.asarray(a, np.float64) - np.asarray(b, np.float64)).max())


def _four_planning(tmp: str) -> dict:
    import jax

    from a2a_jax.composition import CompositionConfig
    from a2a_jax.diffusion.sampling import SamplerConfig
    from a2a_jax.envs.pointmass import make_env
    from a2a_jax.eval.plan_success import animatediff_plan_model
    from a2a_jax.models.idm import ConvEncoderConfig, IDMConfig, InverseDynamics, init_idm
    from a2a_jax.parallel import device_mesh, local_devices, map_shards, shard_batch
    from a2a_jax.planning.codec import animatediff_codec, sharded_codec, standin_codec
    from a2a_jax.planning.planner import VideoPlanner, closed_loop, sharded_plan_model
    from a2a_jax.planning.train_idm import idm_action_fn
    from ports.animatediff import animatediff_cond, load_animatediff_replicas, replica_devices
    from ports.render import RenderConfig

    assert len(jax.devices()) == 4
    out = {}
    mesh1, mesh4 = device_mesh(1), device_mesh(4)
    # concurrent per-device calls: all four wait at one barrier (one after another, the first would time out)
    barrier, threads = threading.Barrier(4, timeout=60), set()

    def meet(i, rows):
        barrier.wait()
        threads.add(threading.get_ident())
        return rows * 10 + i

    met = map_shards(meet, mesh4, np.arange(8.0), concurrent=True)
    assert len(threads) == 4 and len(met.sharding.device_set) == 4
    np.testing.assert_array_equal(np.asarray(met), [0, 10, 21, 31, 42, 52, 63, 73])
    sampler = SamplerConfig(num_steps=2, guidance=None)
    frames = np.random.default_rng(0).integers(0, 256, (4, 64, 64, 3), dtype=np.uint8)

    # JAX models (IPA of two tiny in-domain UNets) inside the closed loop on the point mass
    small, large = _tiny_indomain_plan_model(0), _tiny_indomain_plan_model(1)
    env = make_env()
    idm = InverseDynamics(IDMConfig(conv=ConvEncoderConfig(64, (8, 16, 16), 32), hidden=(32,), action_dim=2))
    idm_fn = idm_action_fn(idm, init_idm(idm, jax.random.key(2)))
    loops = {}
    for mesh in (mesh1, mesh4):
        planner = VideoPlanner(CompositionConfig("ipa"), small, large, standin_codec(), sampler, TASKS, mesh)
        actions, spread = [], []

        def recording_idm(f0, f1):
            spread.append(len(f0.sharding.device_set))
            actions.append(np.asarray(idm_fn(f0, f1)))
            return idm_fn(f0, f1)

        res = closed_loop(env, planner, recording_idm, env.reset(jax.random.key(5), 4), jax.random.key(6), max_steps=2,
                          render=RenderConfig(height=64, width=64), record=4)
        loops[mesh.devices.size] = (res, np.stack(actions), spread)
    (r1, a1, _), (r4, a4, spread4) = loops[1], loops[4]
    assert spread4 == [4, 4] and r4.plans.shape == (2, 4, 3, 64, 64, 3)
    out["loop_plan_gap"], out["loop_action_gap"], out["loop_frame_gap"] = (
        _gap(r1.plans, r4.plans), _gap(a1, a4), _gap(r1.frames, r4.frames))
    assert out["loop_plan_gap"] <= 1 and out["loop_action_gap"] < 1e-3 and out["loop_frame_gap"] == 0
    assert np.abs(a1).mean() > 1e-3  # the actions are not all zero

    # torch AnimateDiff (+ SparseCtrl, VAE codec), one replica per device
    cfg = _tiny_animatediff(tmp + "/ad")
    assert replica_devices(mesh4) == [__import__("torch").device("cpu")] * 4  # every fake CPU device is the host
    ads = load_animatediff_replicas(cfg, mesh4)
    assert all(ad is ads[0] for ad in ads)  # one load per distinct torch device
    (one,) = load_animatediff_replicas(cfg, mesh1)
    calls = []

    def spying(model, i):  # records which device's rows replica i scores
        def pair_fn(x, t, cond):
            calls.append((i, x.shape[0], sorted(d.id for d in x.devices())))
            return model.score.pair_fn(x, t, cond)

        return dataclasses.replace(model, score=dataclasses.replace(model.score, pair_fn=pair_fn))

    replicas = [spying(animatediff_plan_model(ad), i) for i, ad in enumerate(ads)]
    sharded = sharded_plan_model(replicas, mesh4)
    whole = animatediff_plan_model(one)
    codec4 = sharded_codec([animatediff_codec(ad) for ad in ads], mesh4)
    latent4 = codec4.encode(shard_batch(frames[:, None], mesh4))[:, 0]
    latent1 = animatediff_codec(one).encode(frames[:, None])[:, 0]
    out["vae_gap"] = _gap(latent1, latent4)
    x = jax.random.normal(jax.random.key(7), (4, cfg.num_frames, 8, 8, 4))
    t = jax.numpy.array([999, 700, 400, 100], jax.numpy.int32)
    cond4 = sharded.cond(latent4, TASKS)
    pair4 = sharded.score.pair_fn(x, t, cond4)
    pair1 = whole.score.pair_fn(x, t, whole.cond(latent1, TASKS))
    assert sorted(calls) == [(i, 1, [i]) for i in range(4)], calls  # replica i got device i's one env
    assert all(len(e.sharding.device_set) == 4 for e in pair4)
    # ε of 4 envs in one call vs one env per replica call: torch's float32 rounding differs between the two
    # batchings. ports.animatediff hands the UNet a permuted (non-contiguous) latent, on which this tiny
    # UNet + SparseCtrl is within 2.1e-4 of its float64 evaluation (measured, |ε| <= 1.8; 1.2e-5 on a
    # contiguous latent), so the batchings differ by at most ~4e-4 (measured 4.5e-5): EPS_TOL = 1e-3.
    # Another prompt moves ε by ~0.1 (eps_prompt_effect).
    out["eps_gap"] = max(_gap(a, b) for a, b in zip(pair1, pair4))
    # the replicas called from one thread each (the default on several GPUs) give the same ε
    threaded = map_shards(lambda i, xi, ti: replicas[i].score.pair_fn(xi, ti, cond4[i]), mesh4, x, t, concurrent=True)
    out["threaded_eps_gap"] = max(_gap(a, b) for a, b in zip(pair4, threaded))
    assert out["threaded_eps_gap"] < 1e-5
    swapped = whole.score.pair_fn(x, t, animatediff_cond(one, ["a red ball"] * 4, control_latents=latent1))
    out["eps_prompt_effect"] = _gap(pair1[0], swapped[0])
    assert out["vae_gap"] < 1e-4 and out["eps_gap"] < EPS_TOL and out["eps_prompt_effect"] > 100 * out["eps_gap"]
    vanilla = CompositionConfig("vanilla")
    plans = {n: VideoPlanner(vanilla, None, m, c, sampler, TASKS, mesh).plan(None, frames, jax.random.key(8))
             for n, m, c, mesh in ((1, whole, animatediff_codec(one), mesh1), (4, sharded, codec4, mesh4))}
    out["animatediff_plan_gap"] = _gap(plans[1], plans[4])
    assert plans[4].shape == (4, cfg.num_frames - 1, 64, 64, 3) and out["animatediff_plan_gap"] <= 1
    try:
        VideoPlanner(vanilla, None, sharded, codec4, sampler, TASKS[:3], mesh4)
    except ValueError as e:
        out["indivisible"] = str(e)
    assert local_devices(mesh4) == jax.devices()
    return out


def test_sharded_planning_equals_one_device(tmp_path):
    """Closed-loop planning (JAX models) and the torch AnimateDiff planner (one replica per
    device, each fed its device's envs) on 4 devices give the plans and actions of one device."""
    out = run_on_four("_four_planning", tmp_path)
    assert out["loop_plan_gap"] <= 1 and out["loop_action_gap"] < 1e-3 and out["loop_frame_gap"] == 0
    assert out["eps_gap"] < EPS_TOL and out["animatediff_plan_gap"] <= 1
    assert out["indivisible"] == "envs of 3 does not split over 4 devices; use a multiple of 4"


def _four_rewards(tmp: str) -> dict:
    import jax

    from a2a_jax.composition import CompositionConfig
    from a2a_jax.parallel import device_mesh
    from a2a_jax.pretrained import AnimateDiffConfig
    from a2a_jax.rewards.source import RewardConfig, reward_source_from_config
    from a2a_jax.rewards.tadpole import (
        TadpoleConfig,
        composed_reward_model,
        episode_noise,
        tadpole_rewards,
        window_ends,
    )

    mesh1, mesh4 = device_mesh(1), device_mesh(4)
    out = {}
    length, b = 9, 4
    rng = np.random.default_rng(0)
    # JAX: the in-domain model's rewards (context = its 3 frames)
    small = _tiny_indomain_plan_model(0).score
    text = rng.standard_normal((1, 4, 32)).astype(np.float32)
    model = composed_reward_model(CompositionConfig("indomain"), small, None, small_text=text)
    cfg = TadpoleConfig(context_window=3, stride=2, noise_level=700, windows_per_call=2)
    latents = rng.standard_normal((b, length + 1, 8, 8, 4)).astype(np.float32)
    success = (rng.uniform(size=(b, length)) < 0.3).astype(np.float32)
    t, noise = episode_noise(cfg, jax.random.key(0), b, len(window_ends(length, 3, 2)), (8, 8, 4))
    one = tadpole_rewards(model, cfg, latents, success, t, noise)
    four = tadpole_rewards(model, cfg, latents, success, t, noise, mesh4)
    assert len(four.sharding.device_set) == 4
    out["indomain_gap"], out["indomain_spread"] = _gap(one, four), float(np.std(np.asarray(one)))
    try:
        tadpole_rewards(model, cfg, latents[:3], success[:3], t[:3], noise[:3], mesh4)
    except ValueError as e:
        out["indivisible"] = str(e)
    # torch: AnimateDiff rewards through reward_source_from_config, one replica per device
    ad = _tiny_animatediff(tmp + "/ad")
    large = AnimateDiffConfig(**{k: getattr(ad, k) for k in ("base", "motion_adapter", "dtype", "device", "latent_size")},
                              motion_lora="")
    rcfg = RewardConfig(source="tadpole", composition=CompositionConfig("vanilla"), large=large,
                        tadpole=TadpoleConfig(4, 2, noise_level=700, windows_per_call=2))
    frames = rng.integers(0, 256, (b, length + 1, 64, 64, 3), dtype=np.uint8)
    sources = {mesh.devices.size: reward_source_from_config(rcfg, "door-open", mesh) for mesh in (mesh1, mesh4)}
    lats = {d: jax.numpy.stack([src.encode(frames[:, i]) for i in range(length + 1)], 1) for d, src in sources.items()}
    out["vae_gap"] = _gap(lats[1], lats[4])
    # Both meshes score the same latents (one device's). Each device's VAE encodes a batch of a different
    # size, so the latents differ by float32 rounding (vae_gap ~4e-7), which symlog(1000 x) lifts to ~3e-4
    # in the rewards, machine-dependently. On the same latents the two meshes make the same model calls
    # (calls of windows_per_call windows of one episode each, the episode's 4 windows dividing evenly), so
    # their rewards agree up to the host-side float32 sums.
    t, noise = episode_noise(rcfg.tadpole, jax.random.key(1), b, len(window_ends(length, 4, 2)), lats[1].shape[2:])
    got = {mesh.devices.size: tadpole_rewards(sources[mesh.devices.size].model, rcfg.tadpole, lats[1], success, t, noise,
                                              mesh) for mesh in (mesh1, mesh4)}
    out["animatediff_gap"], out["animatediff_spread"] = _gap(got[1], got[4]), float(np.std(np.asarray(got[1])))
    assert len(got[4].sharding.device_set) == 4
    assert out["indomain_gap"] < 1e-4 < out["indomain_spread"] and out["animatediff_gap"] < 1e-3 < out["animatediff_spread"]
    return out


def test_sharded_rewards_equal_one_device(tmp_path):
    """Video-TADPoLe rewards with the episodes split over 4 devices (in-domain JAX model; torch
    AnimateDiff as one replica per device, frames encoded by each device's VAE) equal one device's."""
    out = run_on_four("_four_rewards", tmp_path)
    assert out["indomain_gap"] < 1e-4 and out["animatediff_gap"] < 1e-3 and out["vae_gap"] < 1e-4
    assert out["indivisible"] == "episodes of 3 does not split over 4 devices; use a multiple of 4"


def _four_tdmpc(tmp: str) -> dict:
    import pathlib

    import jax
    import jax.numpy as jnp

    from a2a_jax.config import load_config
    from a2a_jax.parallel import device_mesh, replicate, shard_batch
    from a2a_jax.rl import tdmpc
    from a2a_jax.rl.supervise import SuperviseConfig, train_run

    out = {}
    cfg = tdmpc.TDMPCConfig(iterations=2, num_samples=32, num_elites=4, horizon=3, batch_size=8, enc_dim=16,
                            mlp_dim=32, latent_dim=8, seed_steps=0)
    told = tdmpc.TOLD(cfg, obs_dim=5, action_dim=2)
    rng = np.random.default_rng(0)
    obs, act = rng.standard_normal((4, 21, 5)).astype(np.float32), rng.uniform(-1, 1, (4, 20, 2)).astype(np.float32)
    rew = rng.standard_normal((4, 20)).astype(np.float32)
    runs = {}
    for mesh in (device_mesh(1), device_mesh(4)):
        agent = tdmpc.init_agent(told, jax.random.key(0))
        replay = tdmpc.add_episodes(tdmpc.init_replay(128, 5, 2), jnp.asarray(obs), jnp.asarray(act), jnp.asarray(rew),
                                    horizon=3)
        agent, replay = replicate((agent, replay), mesh)
        state = shard_batch((jnp.asarray(obs[:, 0]), jnp.zeros((4, 3, 2))), mesh)
        action, _ = tdmpc.plan(told, agent.params, *state, jnp.bool_(True), 0, jax.random.key(2), horizon=3,
                               eval_mode=False)
        agent, replay, metrics = tdmpc.update(told, agent, replay, jax.random.key(1), num_updates=5, mesh=mesh)
        runs[mesh.devices.size] = (action, agent, replay, float(metrics["total_loss"]))
    (a1, ag1, rp1, _), (a4, ag4, rp4, _) = runs[1], runs[4]
    assert {len(x.sharding.device_set) for x in jax.tree.leaves(ag4.params)} == {4}
    assert all(x.sharding.is_fully_replicated for x in jax.tree.leaves(ag4.params))
    out["plan_gap"] = _gap(a1, a4)
    out["param_gap"] = max(_gap(x, y) for x, y in zip(jax.tree.leaves(ag1), jax.tree.leaves(ag4)))
    out["priority_gap"] = _gap(rp1.priority, rp4.priority)
    out["param_change"] = max(_gap(x, y) for x, y in zip(jax.tree.leaves(ag1.params),
                                                         jax.tree.leaves(tdmpc.init_agent(told, jax.random.key(0)).params)))
    assert out["plan_gap"] < 1e-5 and out["param_gap"] < 1e-5 < out["param_change"] and out["priority_gap"] < 1e-4
    try:
        tdmpc.update(told, ag4, rp4, jax.random.key(1), num_updates=1, mesh=device_mesh(3))
    except ValueError as e:
        out["indivisible_update"] = str(e)
    # a whole supervise run (random seed steps, planned episodes, updates, evaluation) on 4 devices
    over = ["train_steps=400", "tdmpc.seed_steps=200", "eval_every=400", "eval_episodes=4", "gif_episodes=0",
            "tdmpc.batch_size=16"]
    res = {}
    for d in (1, 4):
        res[d] = train_run(load_config(SuperviseConfig, "tdmpc_tiny", over + [f"devices={d}"]), "pointmass", 0,
                           pathlib.Path(tmp) / f"d{d}")
    out["run_param_gap"] = max(_gap(x, y) for x, y in zip(jax.tree.leaves(res[1].agent), jax.tree.leaves(res[4].agent)))
    out["run_return"] = [res[d].evals[-1]["return"] for d in (1, 4)]
    assert {len(x.sharding.device_set) for x in jax.tree.leaves(res[4].agent.params)} == {4}
    try:
        load_config(SuperviseConfig, "tdmpc_tiny", ["devices=4", "n_envs=6"]).mesh()
    except ValueError as e:
        out["indivisible_envs"] = str(e)
    return out


def test_data_parallel_tdmpc_equals_one_device(tmp_path):
    """TD-MPC on 4 devices: planning over split envs, 5 updates with the batch split and the agent
    replicated, and a short supervise run, all equal one device within float tolerance."""
    out = run_on_four("_four_tdmpc", tmp_path)
    assert out["plan_gap"] < 1e-5 and out["param_gap"] < 1e-5 and out["run_param_gap"] < 1e-3
    assert out["indivisible_update"] == "tdmpc.batch_size of 8 does not split over 3 devices; use a multiple of 3"
    assert out["indivisible_envs"] == "n_envs of 6 does not split over 4 devices; use a multiple of 4"


def test_jax_devices_map_to_torch_devices():
    pytest.importorskip("torch")
    import collections

    import jax
    import torch

    from ports.dlpack import torch_device

    gpu = collections.namedtuple("Device", "platform local_hardware_id")("gpu", 2)
    assert torch_device(gpu) == torch.device("cuda", 2)
    assert torch_device(jax.devices("cpu")[0]) == torch.device("cpu")
    with pytest.raises(ValueError, match="tpu"):
        torch_device(collections.namedtuple("Device", "platform local_hardware_id")("tpu", 0))
