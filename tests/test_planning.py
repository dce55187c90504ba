"""Visual planning: inverse dynamics training, the closed loop (oracle planner), eval tables,
checkpoint refusals, the planner's composed sampler, the VC-1 loader."""

import dataclasses
import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from a2a_jax.config import load_config
from a2a_jax.eval.plan_tables import aggregate, markdown, merge_rows, write_tables
from a2a_jax.models.idm import ConvEncoderConfig, IDMConfig, InverseDynamics, ViTConfig, ViTEncoder, init_idm
from a2a_jax.planning.train_idm import IDMTrainConfig, Transitions, train_idm, transition_index

TINY_IDM = IDMConfig(conv=ConvEncoderConfig(32, (8, 16, 16), 32), hidden=(32,))


# ------------------------------------------------------------------------------------ tables


def _rows(method, task, seen, successes, steps):
    """successes[seed] = list of rollout bools; steps[seed] = list of first-success steps."""
    return [{"method": method, "task": task, "seen": seen, "seed": s, "rollout": r, "success": ok,
             "steps": st if ok else -1}
            for s, (oks, sts) in enumerate(zip(successes, steps)) for r, (ok, st) in enumerate(zip(oks, sts))]


def test_table_aggregation_matches_hand_computed_values(tmp_path):
    T, F = True, False
    a = _rows("ipa", "door-close", True, [[T, F, F], [F] * 3, [F] * 3, [F] * 3, [F] * 3],
              [[40, 0, 0]] + [[0] * 3] * 4)
    b = _rows("ipa", "door-open", False, [[T] * 3, [T] * 3, [T, T, F], [T] * 3, [T] * 3],
              [[10, 20, 30]] * 5)
    c = _rows("pa", "door-close", True, [[T, T, F]], [[50, 70, 0]])
    table = aggregate(a + b + c)
    ipa = table["cells"]["ipa"]
    # per-seed success %: door-close [33.3, 0, 0, 0, 0]; door-open [100, 100, 66.7, 100, 100]
    assert ipa["door-close"]["mean"] == pytest.approx(100 / 15)
    assert ipa["door-close"]["std"] == pytest.approx(math.sqrt(((100 / 3 - 100 / 15) ** 2 + 4 * (100 / 15) ** 2) / 4))
    assert round(ipa["door-close"]["std"], 1) == 14.9  # the paper's value for one success in 15
    assert ipa["door-open"]["mean"] == pytest.approx(100 - 100 / 15)
    assert ipa["door-open"]["steps_mean"] == pytest.approx((4 * 60 + 30) / 14)
    assert ipa["door-close"]["steps_mean"] == 40.0 and ipa["door-close"]["successes"] == 1
    assert table["overall"]["ipa"] == pytest.approx(50.0)
    pa = table["cells"]["pa"]["door-close"]
    assert pa["mean"] == pytest.approx(200 / 3) and pa["std"] is None and pa["steps_mean"] == 60.0
    md = markdown(table)
    assert "6.7 ± 14.9" in md and "93.3 ± 14.9" in md and "door-close*" in md and "| 50.0" in md
    assert "n/a" in md  # pa has no door-open cell
    paths = write_tables(table, tmp_path, log=lambda s: None)
    lines = paths["csv"].read_text().splitlines()
    assert lines[0].startswith("method,task,seen,success_mean,success_std")
    assert "ipa,door-close,True,6.6667,14.9071,5,15,1,40.00" in lines
    assert json.loads(paths["json"].read_text())["overall"]["ipa"] == pytest.approx(50.0)


def test_separate_runs_merge_newest_row_wins():
    old = _rows("ipa", "soccer", False, [[False] * 3], [[0] * 3])
    new = _rows("ipa", "soccer", False, [[True, False, False]], [[12, 0, 0]])
    other = _rows("pa", "soccer", False, [[False] * 3], [[0] * 3])
    table = aggregate(merge_rows(old + other, new))
    assert table["cells"]["ipa"]["soccer"]["mean"] == pytest.approx(100 / 3)
    assert table["methods"] == ["ipa", "pa"]
    with pytest.raises(ValueError, match="lacks"):
        merge_rows([{"method": "x"}])


# ----------------------------------------------------------------------- checkpoint refusals


def test_eval_plan_refuses_missing_checkpoints_before_env_work(tmp_path, monkeypatch):
    import a2a_jax.eval.plan_success as plan

    def no_env(*a, **k):
        raise AssertionError("an environment was built before the checkpoint check")

    monkeypatch.setattr(plan, "make_env", no_env)
    cfg = load_config(plan.EvalPlanConfig, "eval_plan", [
        f"idm={tmp_path / 'no_idm'}", f"out_dir={tmp_path / 'out'}", "tasks=[drawer-open]",
        f"methods=[{{name: ipa, mode: ipa, indomain: {tmp_path / 'no_indomain'}, large: {tmp_path / 'no_ad'}}}]"])
    with pytest.raises(FileNotFoundError) as err:
        plan.evaluate(cfg)
    msg = str(err.value)
    assert "no_idm" in msg and "no_indomain" in msg and "no_ad" in msg and "nothing was run" in msg
    assert not (tmp_path / "out").exists()
    from a2a_jax.cli import main

    assert main(["eval-plan", f"idm={tmp_path / 'no_idm'}", "tasks=[drawer-open]",
                 "methods=[{name: oracle, mode: oracle}]", f"out_dir={tmp_path / 'out'}"]) == 2
    with pytest.raises(Exception, match="unknown task"):
        plan.validate(dataclasses.replace(cfg, tasks=("drawer-opn",)))


# ------------------------------------------------------------------------ inverse dynamics


def _square_transitions(n_eps=6, steps=12, size=32, seed=0) -> Transitions:
    """A bright square moving by the action's xy (pixels) each step: learnable inverse dynamics."""
    rng = np.random.default_rng(seed)
    actions = rng.uniform(-1, 1, (n_eps, steps, 4)).astype(np.float32)
    actions[..., 2:] = 0.0
    pos = np.zeros((n_eps, steps + 1, 2))
    pos[:, 0] = rng.uniform(10, 22, (n_eps, 2))
    for t in range(steps):
        pos[:, t + 1] = np.clip(pos[:, t] + 2.0 * actions[:, t, :2], 4, size - 5)
    yy, xx = np.mgrid[:size, :size]
    frames = np.zeros((n_eps, steps + 1, size, size, 3), np.uint8)
    inside = (np.abs(yy - pos[..., 0, None, None]) < 3) & (np.abs(xx - pos[..., 1, None, None]) < 3)
    frames[inside] = 255
    return Transitions(frames, actions, transition_index(np.full(n_eps, steps), steps))


def test_idm_loss_falls_and_resume_equals_uninterrupted_run(tmp_path):
    data = _square_transitions()
    cfg = IDMTrainConfig(model=TINY_IDM, epochs=12, batch_size=16, lr=3e-3, log_every=1000, ckpt_every=8,
                         out_dir=str(tmp_path / "full"))
    full = train_idm(cfg, data)
    assert full.total_steps == 12 * (72 // 16)
    first, last = np.mean(full.losses[:4]), np.mean(full.losses[-4:])
    assert last < 0.6 * first, (first, last)
    # a run killed after 24 steps (its last checkpoint: step 24) and resumed ends where the full run ends
    half = dataclasses.replace(cfg, epochs=6, out_dir=str(tmp_path / "half"))
    train_idm(half, data)
    resumed = train_idm(dataclasses.replace(cfg, out_dir=half.out_dir, resume=True), data)
    assert resumed.start_step == 24
    for a, b in zip(jax.tree.leaves(full.state.params), jax.tree.leaves(resumed.state.params)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    with pytest.raises(Exception, match="resume=true"):
        train_idm(cfg, data)


def test_idm_resume_skips_a_corrupt_checkpoint_and_refuses_when_none_verifies(tmp_path, capsys):
    from test_runs import damage_checkpoint

    from a2a_jax.checkpoints import CheckpointError

    data = _square_transitions(n_eps=2)
    cfg = IDMTrainConfig(model=TINY_IDM, epochs=4, batch_size=8, ckpt_every=2, keep_checkpoints=2, log_every=1000,
                         out_dir=str(tmp_path / "run"))
    full = train_idm(dataclasses.replace(cfg, out_dir=str(tmp_path / "full"), epochs=6), data)
    train_idm(cfg, data)  # 4 epochs of 3 steps: checkpoints 10 and 12 kept
    damage_checkpoint(tmp_path / "run" / "checkpoints" / "12", "flip")
    resumed = train_idm(dataclasses.replace(cfg, epochs=6, resume=True), data)
    assert resumed.start_step == 10 and "checkpoint step 12 in" in capsys.readouterr().out
    for a, b in zip(jax.tree.leaves(full.state.params), jax.tree.leaves(resumed.state.params)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    for step in (16, 18):
        damage_checkpoint(tmp_path / "run" / "checkpoints" / str(step), "truncate")
    with pytest.raises(CheckpointError, match=r"no checkpoint in .* verifies \(step 18: default/_METADATA .*; step 16"):
        train_idm(dataclasses.replace(cfg, epochs=8, resume=True), data)


def test_idm_pairs_with_gaps_target_the_mean_action_and_stay_inside_the_episode():
    from a2a_jax.planning.train_idm import pair_gaps

    frames = np.arange(2 * 6).reshape(2, 6, 1, 1, 1).astype(np.uint8)  # frame value = 6 e + t
    actions = np.arange(2 * 5 * 4, dtype=np.float32).reshape(2, 5, 4)
    data = Transitions(frames, actions, transition_index(np.array([5, 3]), 5))  # episode 1 ends after 3 steps
    rows = np.array([0, 1, 5, 6])  # (0, 0), (0, 1), (1, 0), (1, 1)
    x0, x1, target = data.batch(rows, np.array([3, 1, 2, 4]))
    assert x0.ravel().tolist() == [0, 1, 6, 7] and x1.ravel().tolist() == [3, 2, 8, 9]  # (1, 1) + 4 cut to step 3
    np.testing.assert_allclose(target[0], actions[0, 0:3].mean(0))
    np.testing.assert_allclose(target[2], actions[1, 0:2].mean(0))
    np.testing.assert_allclose(target[3], actions[1, 1:3].mean(0))
    np.testing.assert_array_equal(data.batch(rows)[2], actions[[0, 0, 1, 1], [0, 1, 0, 1]])
    gaps = pair_gaps(7, 1000, 4, seed=0)
    assert set(gaps.tolist()) == {1, 2, 3, 4} and np.array_equal(gaps, pair_gaps(7, 1000, 4, seed=0))
    assert pair_gaps(7, 10, 1, seed=0) is None


def test_early_fusion_idm_sees_the_pair_as_channels_and_learns(tmp_path):
    early = dataclasses.replace(TINY_IDM, fusion="early")
    params = init_idm(InverseDynamics(early), jax.random.key(0), (32, 32))
    assert params["encoder"]["conv_0"]["kernel"].shape == (3, 3, 9, 8)  # frame, next frame, difference
    assert params["head"]["hidden_0"]["kernel"].shape == (32, 32)  # one embedding, not two
    data = _square_transitions()
    run = train_idm(IDMTrainConfig(model=early, epochs=12, batch_size=16, lr=3e-3, log_every=1000,
                                   out_dir=str(tmp_path / "early")), data)
    first, last = np.mean(run.losses[:4]), np.mean(run.losses[-4:])
    assert last < 0.6 * first, (first, last)
    with pytest.raises(ValueError, match="'early' with encoder 'conv' only"):
        IDMConfig(encoder="vc1", fusion="early")


def test_idm_nan_loss_stops_naming_the_step(tmp_path):
    data = _square_transitions(n_eps=2)
    bad = Transitions(data.inputs, np.full_like(data.actions, np.nan), data.index)
    cfg = IDMTrainConfig(model=TINY_IDM, epochs=1, batch_size=8, out_dir=str(tmp_path / "nan"))
    with pytest.raises(FloatingPointError, match="at step 1"):
        train_idm(cfg, bad)


def test_vc1_encoder_needs_a_local_folder_and_loads_timm_weights(tmp_path):
    """The VC-1 loader maps a timm/MAE ViT state dict onto the Flax ViT; checked against torch's
    own pre-norm transformer layers (the same block as timm's) on a tiny ViT."""
    torch = pytest.importorskip("torch")
    torch.set_num_threads(1)
    from a2a_jax.models.idm import load_frozen_encoder

    with pytest.raises(FileNotFoundError, match="vc1_path"):
        load_frozen_encoder(IDMConfig(encoder="vc1", vc1_path=str(tmp_path / "missing")))
    vit = ViTConfig(image_size=32, patch=8, width=32, depth=2, heads=4)
    torch.manual_seed(0)
    D = vit.width
    conv = torch.nn.Conv2d(3, D, vit.patch, vit.patch)
    layers = [torch.nn.TransformerEncoderLayer(D, vit.heads, 4 * D, dropout=0.0, activation="gelu",
                                               layer_norm_eps=1e-6, batch_first=True, norm_first=True)
              for _ in range(vit.depth)]
    norm = torch.nn.LayerNorm(D, eps=1e-6)
    cls = torch.randn(1, 1, D) * 0.02
    pos = torch.randn(1, 1 + (vit.image_size // vit.patch) ** 2, D) * 0.02
    sd = {"cls_token": cls, "pos_embed": pos, "patch_embed.proj.weight": conv.weight, "patch_embed.proj.bias": conv.bias,
          "norm.weight": norm.weight, "norm.bias": norm.bias, "mask_token": torch.zeros(1, 1, D),
          "decoder_embed.weight": torch.zeros(4, D)}
    for i, layer in enumerate(layers):
        b = f"blocks.{i}"
        sd.update({f"{b}.norm1.weight": layer.norm1.weight, f"{b}.norm1.bias": layer.norm1.bias,
                   f"{b}.attn.qkv.weight": layer.self_attn.in_proj_weight, f"{b}.attn.qkv.bias": layer.self_attn.in_proj_bias,
                   f"{b}.attn.proj.weight": layer.self_attn.out_proj.weight, f"{b}.attn.proj.bias": layer.self_attn.out_proj.bias,
                   f"{b}.norm2.weight": layer.norm2.weight, f"{b}.norm2.bias": layer.norm2.bias,
                   f"{b}.mlp.fc1.weight": layer.linear1.weight, f"{b}.mlp.fc1.bias": layer.linear1.bias,
                   f"{b}.mlp.fc2.weight": layer.linear2.weight, f"{b}.mlp.fc2.bias": layer.linear2.bias})
    folder = tmp_path / "vc1"
    folder.mkdir()
    torch.save({"model": {f"module.{k}": v.detach().clone() for k, v in sd.items()}}, folder / "vc1_vitb.pth")
    params = load_frozen_encoder(IDMConfig(encoder="vc1", vit=vit, vc1_path=str(folder)))
    frames = np.random.default_rng(0).integers(0, 256, (2, 32, 32, 3), dtype=np.uint8)
    ours = np.asarray(ViTEncoder(vit).apply({"params": params}, jnp.asarray(frames)))
    with torch.no_grad():
        x = torch.from_numpy(frames).permute(0, 3, 1, 2).float() / 255.0
        x = (x - torch.tensor([0.485, 0.456, 0.406])[:, None, None]) / torch.tensor([0.229, 0.224, 0.225])[:, None, None]
        h = conv(x).flatten(2).transpose(1, 2)
        h = torch.cat([cls.expand(2, -1, -1), h], 1) + pos
        for layer in layers:
            h = layer(h)
        ref = norm(h)[:, 0].numpy()
    np.testing.assert_allclose(ours, ref, atol=2e-4, rtol=2e-4)
    wrong = ViTConfig(image_size=32, patch=8, width=32, depth=2, heads=4, mlp_ratio=2.0)
    with pytest.raises(ValueError, match="fc1"):
        load_frozen_encoder(IDMConfig(encoder="vc1", vit=wrong, vc1_path=str(folder)))


# --------------------------------------------------------------------------- planner wiring


def _tiny_indomain_plan_model(seed, latent=8):
    from a2a_jax.composition import indomain_score_model
    from a2a_jax.diffusion.schedule import make_schedule
    from a2a_jax.models import IndomainUNet, init_params
    from a2a_jax.planning.planner import PlanModel
    from a2a_jax.train.indomain import IndomainTrainConfig

    mcfg = dataclasses.replace(load_config(IndomainTrainConfig, "indomain_tiny").model, latent_size=latent)
    model = IndomainUNet(mcfg)
    params = init_params(model, jax.random.key(seed), text_len=4)
    text = jax.random.normal(jax.random.key(seed + 10), (2, 4, mcfg.text_dim))
    return PlanModel(indomain_score_model(model, params, make_schedule()),
                     lambda latent, tasks: {"frame": latent, "text": text[: len(tasks)]})


def test_video_planner_conditions_each_env_on_its_own_frame():
    """The batched IPA plan equals the composed DDIM sample computed by hand from each env's
    encoded frame, and swapping the envs' frames swaps their plans."""
    from a2a_jax.composition import CompositionConfig, composed_eps_fn
    from a2a_jax.diffusion.sampling import SamplerConfig, ddim_sample
    from a2a_jax.planning.codec import standin_codec
    from a2a_jax.planning.planner import VideoPlanner

    small, large = _tiny_indomain_plan_model(0), _tiny_indomain_plan_model(1)
    codec, comp = standin_codec(), CompositionConfig("ipa")
    planner = VideoPlanner(comp, small, large, codec, SamplerConfig(num_steps=3, guidance=None), ["reach", "reach"])
    frames = np.random.default_rng(0).integers(0, 256, (2, 64, 64, 3), dtype=np.uint8)
    key = jax.random.key(3)
    plan = planner.plan(None, frames, key)
    assert plan.shape == (2, 3, 64, 64, 3) and plan.dtype == np.uint8
    latent = codec.encode(jnp.asarray(frames)[:, None])[:, 0]
    eps_fn, _ = composed_eps_fn(comp, small.score, large.score)
    x_T = jax.random.normal(key, (2, 3, 8, 8, 4))
    cond = {"small": small.cond(latent, ["reach"] * 2), "large": large.cond(latent, ["reach"] * 2)}
    want = np.asarray(codec.decode(ddim_sample(eps_fn, small.score.schedule, x_T, cond, num_steps=3)))
    assert np.abs(plan.astype(int) - want.astype(int)).max() <= 1
    swapped = VideoPlanner(comp, small, large, codec, SamplerConfig(num_steps=3, guidance=None), ["reach"] * 2)
    other = swapped.plan(None, frames[::-1].copy(), key)
    assert np.abs(other.astype(int) - plan.astype(int)).mean() > 1.0  # the frame matters
    with pytest.raises(ValueError, match="latents"):
        planner.plan(None, frames[:, :32, :32], key)
    with pytest.raises(ValueError, match="guidance"):
        VideoPlanner(comp, small, large, codec, SamplerConfig(num_steps=3), ["reach"] * 2)


def test_video_planner_for_other_tasks_keeps_its_compiled_sampler():
    """A planner re-aimed at other tasks plans what a fresh planner for them plans, without a new compile."""
    from a2a_jax.composition import CompositionConfig
    from a2a_jax.diffusion.sampling import SamplerConfig
    from a2a_jax.planning.codec import standin_codec
    from a2a_jax.planning.planner import PlanModel, VideoPlanner

    base = _tiny_indomain_plan_model(0)
    per_task = {"reach": 0.0, "push": 1.0}  # a task-dependent text embedding
    def pair_fn(x, t, cond):  # ε(·|text) moves with the task's embedding
        return 0.1 * x + cond["text"].mean((1, 2))[:, None, None, None, None], 0.1 * x

    score = dataclasses.replace(base.score, pair_fn=pair_fn)
    small = PlanModel(score, lambda latent, tasks: {
        "frame": latent, "text": jnp.stack([jnp.full((4, 32), per_task[t]) for t in tasks])})
    sampler, comp = SamplerConfig(num_steps=2, guidance=None), CompositionConfig("indomain")
    frames = np.random.default_rng(0).integers(0, 256, (2, 64, 64, 3), dtype=np.uint8)
    reach = VideoPlanner(comp, small, None, standin_codec(), sampler, ["reach"] * 2)
    reach.plan(None, frames, jax.random.key(1))
    push = reach.for_tasks(["push"] * 2)
    got = push.plan(None, frames, jax.random.key(1))
    fresh = VideoPlanner(comp, small, None, standin_codec(), sampler, ["push"] * 2).plan(None, frames, jax.random.key(1))
    np.testing.assert_array_equal(got, fresh)
    assert push._sample is reach._sample and reach._sample._cache_size() == 1  # both tasks' plans: one compile
    latent, x_T = standin_codec().encode(jnp.asarray(frames)[:, None])[:, 0], jax.random.normal(jax.random.key(2), (2, 3, 8, 8, 4))
    samples = [p._sample(x_T, p.cond(latent, p.tasks), jax.random.key(3)) for p in (reach, push)]
    assert float(jnp.abs(samples[0] - samples[1]).mean()) > 0.1  # the task reaches the sample


def test_standin_codec_round_trip_is_the_block_mean():
    from a2a_jax.planning.codec import standin_codec

    codec = standin_codec()
    frames = np.random.default_rng(1).integers(0, 256, (1, 2, 16, 16, 3), dtype=np.uint8)
    z = codec.encode(jnp.asarray(frames))
    assert z.shape == (1, 2, 2, 2, 4)
    rgb = np.asarray(z) @ np.asarray(__import__("a2a_jax.data.latents", fromlist=["LATENT_RGB"]).LATENT_RGB)
    block = frames.reshape(1, 2, 2, 8, 2, 8, 3).mean((3, 5)) / 127.5 - 1.0
    np.testing.assert_allclose(rgb, block, atol=1e-5)
    with pytest.raises(ValueError, match="uint8"):
        codec.encode(jnp.zeros((1, 2, 16, 16, 3)))


# ---------------------------------------------------------------- closed loop, oracle planner


def test_closed_loop_takes_actions_per_plan_from_consecutive_planned_frames():
    """actions_per_plan = k (the official plan_count): one plan per k agent steps, action i from
    the pair (observation, plan 0), (plan 0, plan 1), ... as the official loop; k above the planned
    frames is refused naming the field."""
    from a2a_jax.config import ConfigError
    from a2a_jax.envs.pointmass import make_env
    from a2a_jax.planning.planner import closed_loop
    from ports.render import RenderConfig

    env, render = make_env(), RenderConfig(height=16, width=16)

    class CountingPlanner:  # plan frame j of call c is filled with 10 c + j + 1
        plan_frames, calls = 4, 0

        def plan(self, state, frames, key):
            self.calls += 1
            fill = 10 * (self.calls - 1) + np.arange(1, 5, dtype=np.uint8)
            return np.broadcast_to(fill[None, :, None, None, None], (frames.shape[0], 4, *frames.shape[1:])).copy()

    pairs = []

    def idm(f0, f1):
        pairs.append((int(np.asarray(f0)[0, 0, 0, 0]), int(np.asarray(f1)[0, 0, 0, 0])))
        return jnp.zeros((f0.shape[0], 2))

    planner = CountingPlanner()
    res = closed_loop(env, planner, idm, env.reset(jax.random.key(0), 2), jax.random.key(1), max_steps=7,
                      render=render, record=1, actions_per_plan=3)
    assert planner.calls == 3 and res.steps == 7 and res.plans.shape[0] == 7
    assert [b for _, b in pairs] == [1, 2, 3, 11, 12, 13, 21]  # each plan's frames in order
    assert [a for a, _ in pairs][1:3] == [1, 2] and [a for a, _ in pairs][4:6] == [11, 12]  # then planned -> planned
    with pytest.raises(ConfigError, match="actions_per_plan must be in \\[1, 4\\]"):
        closed_loop(env, CountingPlanner(), idm, env.reset(jax.random.key(0), 2), jax.random.key(1), max_steps=2,
                    render=render, actions_per_plan=5)


@pytest.mark.slow
def test_oracle_planner_with_trained_idm_solves_drawer_open(tmp_path_factory):
    """The closed loop with the expert's next frame as the plan and an IDM trained on 8 expert +
    8 suboptimal drawer-open demos (64 px, 40 epochs) solves at least 5 of 8 fresh inits (4 seeds
    x 2 rollouts) within 200 steps, through `a2a eval-plan`'s runner (table, results, GIF); an
    untrained IDM solves none. Measured: 6/8, first successes at 86-131 steps (the expert alone
    ~90). The misses hover above the handle: the expert first aligns x and y within 6 cm, and
    x is mostly depth from corner2, under a pixel per step at 64 px (held-out sign agreement of
    the IDM's x action 0.7, y and z 0.95). ~10 min on a 2-core CPU, hence slow."""
    from a2a_jax.data.collect import CollectConfig, PolicySpec, collect
    from a2a_jax.eval.plan_success import EvalPlanConfig, PlanMethod, evaluate
    from ports.render import RenderConfig

    root = tmp_path_factory.mktemp("oracle")
    render = RenderConfig(height=64, width=64, fast=True)
    collect(CollectConfig(out=str(root / "demos"), tasks=("drawer-open",), batch_size=4, max_steps=120,
                          render=render, policies=(PolicySpec("expert", 1.0, 8), PolicySpec("suboptimal", 0.3, 8))),
            log=lambda s: None)
    cfg = load_config(IDMTrainConfig, "idm_tiny", [f"data.path={root / 'demos'}", f"out_dir={root / 'idm'}",
                                                    "epochs=40", "log_every=1000"])
    result = train_idm(cfg)
    assert np.mean(result.losses[-20:]) < 0.25 * np.mean(result.losses[:20])
    ev = EvalPlanConfig(methods=(PlanMethod("oracle", "oracle"),), tasks=("drawer-open",), seeds=(100, 101, 102, 103),
                        rollouts=2, max_steps=200, action_repeat=1, idm=str(root / "idm"), codec="standin", render=render,
                        out_dir=str(root / "eval"))
    table = evaluate(ev, log=lambda s: None)
    cell = table["cells"]["oracle"]["drawer-open"]
    assert cell["successes"] >= 5, cell
    assert (root / "eval" / "gifs" / "oracle" / "drawer-open.gif").stat().st_size > 0
    untrained = dataclasses.replace(cfg, epochs=0, out_dir=str(root / "idm0"))
    (root / "idm0").mkdir()
    import yaml

    from a2a_jax.checkpoints import Checkpoints
    from a2a_jax.config import to_dict
    from a2a_jax.planning.train_idm import initial_state

    (root / "idm0" / "config.yaml").write_text(yaml.safe_dump(to_dict(untrained), sort_keys=False))
    store = Checkpoints(root / "idm0")
    store.save(0, initial_state(untrained, InverseDynamics(untrained.model), (64, 64)))
    store.close()
    none = evaluate(dataclasses.replace(ev, idm=str(root / "idm0"), out_dir=str(root / "eval0")), log=lambda s: None)
    assert none["cells"]["oracle"]["drawer-open"]["successes"] == 0
