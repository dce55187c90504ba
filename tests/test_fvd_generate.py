"""Free-form generation and continued denoising for every adaptation mode (through
composed_eps_fn + DDIM), and ``a2a fvd`` end to end on tiny models (stand-in codec, random I3D),
the same through two Ray workers as in one process."""

import dataclasses
import json
import pathlib

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from a2a_jax import cli
from a2a_jax.composition import MODES, CompositionConfig, composed_eps_fn, indomain_score_model
from a2a_jax.config import load_config
from a2a_jax.diffusion.sampling import SamplerConfig, continued_denoising, ddim_sample
from a2a_jax.diffusion.schedule import make_schedule
from a2a_jax.eval.generate import ContinuedConfig, VideoGenerator
from a2a_jax.models import IndomainUNet, init_params
from a2a_jax.planning.codec import standin_codec, standin_text
from a2a_jax.planning.planner import PlanModel
from a2a_jax.train.indomain import IndomainTrainConfig

ROOT = pathlib.Path(__file__).resolve().parents[1]
P = 8  # generated frames (I3D needs 1 + 8)
SAMPLER = SamplerConfig(num_steps=2, guidance=None)
TASKS = ("reach", "door-open")


def _plan_model(seed, frames, lead=0, jittable=True):
    """A tiny random in-domain UNet as a PlanModel (text: each task's stand-in embedding).
    ``jittable=False`` makes its pair_fn untraceable (host round trip), like a torch model."""
    mcfg = dataclasses.replace(load_config(IndomainTrainConfig, "indomain_tiny").model, latent_size=8, frames=frames)
    model = IndomainUNet(mcfg)
    score = indomain_score_model(model, init_params(model, jax.random.key(seed), text_len=4), make_schedule())
    if not jittable:
        pair = score.pair_fn
        score = dataclasses.replace(score, name=f"host{seed}", jittable=False,
                                    pair_fn=lambda x, t, c: tuple(jnp.asarray(np.asarray(e)) for e in pair(x, t, c)))
    cond = lambda latent, tasks: {"frame": latent, "text": jnp.asarray(standin_text(list(tasks), 4, mcfg.text_dim))}
    return PlanModel(score, cond, leading_frames=lead)


@pytest.fixture(scope="module")
def models():
    return {"small": _plan_model(0, P), "large": _plan_model(1, P + 1, lead=1, jittable=False)}


def _frames(seed, n=2, t=1 + P):
    rng = np.random.default_rng(seed)
    base = rng.integers(0, 256, (n, 1, 8, 8, 3))
    clip = np.clip(base + rng.integers(-20, 20, (n, t, 8, 8, 3)), 0, 255)
    return np.repeat(np.repeat(clip, 8, axis=2), 8, axis=3).astype(np.uint8)  # 64 x 64, blocky


def test_free_form_every_mode_is_the_composed_ddim_sample(models):
    codec = standin_codec()
    first = _frames(0)[:, 0]
    latent = codec.encode(jnp.asarray(first)[:, None])[:, 0]
    key = jax.random.key(7)
    videos = {}
    for mode in MODES:
        comp = CompositionConfig(mode)
        gen = VideoGenerator(comp, models["small"], models["large"], codec, SAMPLER)
        assert gen.clip_frames == 1 + P
        video = gen.free_form(first, TASKS, key)
        assert video.shape == (2, 1 + P, 64, 64, 3) and video.dtype == np.uint8
        np.testing.assert_array_equal(video[:, 0], first)
        # by hand: the composed ε, DDIM from x_T ~ normal(key), the large model's leading frame dropped
        small = models["small"] if comp.uses_small else None
        large = models["large"] if comp.uses_large else None
        eps_fn, jittable = composed_eps_fn(comp, small and small.score, large and large.score)
        assert jittable == (mode == "indomain")
        frames, lead = (P + 1, 1) if large else (P, 0)
        cond = {k: m.cond(latent, TASKS) for k, m in (("small", small), ("large", large)) if m is not None}
        x_T = jax.random.normal(key, (2, frames, 8, 8, 4))
        x0 = ddim_sample(eps_fn, make_schedule(), x_T, cond, num_steps=2, jit=jittable)
        want = np.asarray(codec.decode(x0[:, lead:]))
        assert np.abs(video[:, 1:].astype(int) - want.astype(int)).max() <= 1, mode
        videos[mode] = video
    differ = lambda a, b: np.abs(videos[a].astype(int) - videos[b].astype(int)).mean() > 0.5
    assert differ("indomain", "ipa") and differ("pa", "ipa") and differ("vanilla", "finetune")  # w 2.5 vs 7.5
    np.testing.assert_array_equal(videos["vanilla"], videos["dreambooth"])  # same model, same w here
    # each video follows its own first frame and task: swapping the batch swaps the videos' conditioning
    gen = VideoGenerator(CompositionConfig("ipa"), models["small"], models["large"], codec, SAMPLER)
    swapped = gen.free_form(first[::-1].copy(), TASKS[::-1], key)
    assert np.abs(swapped[:, 1:].astype(int) - videos["ipa"][:, 1:].astype(int)).mean() > 0.5


def test_continued_denoising_matches_the_sampler_and_recovers_the_clip_at_low_noise(models):
    codec = standin_codec()
    clips = _frames(1)
    key = jax.random.key(3)
    comp = CompositionConfig("ipa")
    gen = VideoGenerator(comp, models["small"], models["large"], codec, SAMPLER, ContinuedConfig(700, 2))
    den, noised = gen.continued(clips, TASKS, key)
    assert den.shape == noised.shape == clips.shape
    np.testing.assert_array_equal(den[:, 0], clips[:, 0])
    latents = codec.encode(jnp.asarray(clips))
    eps_fn, _ = composed_eps_fn(comp, models["small"].score, models["large"].score)
    cond = {"small": models["small"].cond(latents[:, 0], TASKS), "large": models["large"].cond(latents[:, 0], TASKS)}
    x, x_t = continued_denoising(eps_fn, make_schedule(), latents, cond, key=key, noise_level=700, num_steps=2, jit=False)
    assert np.abs(den[:, 1:].astype(int) - np.asarray(codec.decode(x[:, 1:])).astype(int)).max() <= 1
    assert np.abs(noised[:, 1:].astype(int) - np.asarray(codec.decode(x_t[:, 1:])).astype(int)).max() <= 1
    # the less noise, the nearer the (random-weight) models bring the clip back to the truth
    err = lambda v: np.abs(v[:, 1:].astype(int) - clips[:, 1:].astype(int)).mean()
    errs = [err(VideoGenerator(comp, models["small"], models["large"], codec, SAMPLER, ContinuedConfig(level, 1))
                .continued(clips, TASKS, key)[0]) for level in (5, 100)]
    assert errs[0] < errs[1] < err(den), (errs, err(den))
    assert errs[0] < err(den) / 2
    # the in-domain model alone (no leading frame): state = frames 1..P, frame 0 conditions
    alone = VideoGenerator(CompositionConfig("indomain"), models["small"], None, codec, SAMPLER, ContinuedConfig(700, 2))
    d2, _ = alone.continued(clips, TASKS, key)
    x2, _ = continued_denoising(*[composed_eps_fn(CompositionConfig("indomain"), models["small"].score, None)[0]],
                                make_schedule(), latents[:, 1:], {"small": cond["small"]}, key=key,
                                noise_level=700, num_steps=2)
    assert np.abs(d2[:, 1:].astype(int) - np.asarray(codec.decode(x2)).astype(int)).max() <= 1


def test_generator_refuses_bad_inputs(models):
    codec = standin_codec()
    gen = VideoGenerator(CompositionConfig("indomain"), models["small"], None, codec, SAMPLER)
    with pytest.raises(ValueError, match=r"clips must be \(B, 9, H, W, 3\)"):
        gen.continued(_frames(0, t=5), TASKS, jax.random.key(0))
    with pytest.raises(ValueError, match="do not encode to the models' \\(8, 8\\) latents"):
        gen.free_form(np.zeros((2, 32, 32, 3), np.uint8), TASKS, jax.random.key(0))
    with pytest.raises(ValueError, match="2 videos but 1 task"):
        gen.free_form(_frames(0)[:, 0], TASKS[:1], jax.random.key(0))
    with pytest.raises(ValueError, match="guidance must be null"):
        VideoGenerator(CompositionConfig("indomain"), models["small"], None, codec, SamplerConfig())
    with pytest.raises(ValueError, match="needs the large"):
        VideoGenerator(CompositionConfig("ipa"), models["small"], None, codec, SAMPLER)


# ----------------------------------------------------------------------------- a2a fvd


def write_demos(root, tasks, episodes=3, steps=12, size=64, seed=0):
    """A complete a2a-demos dataset of moving blocks (every episode successful)."""
    from a2a_jax.data.format import FORMAT, VERSION, sha256_file, shard_file, write_manifest, write_npz
    from a2a_jax.prompts import prompts_for

    rng = np.random.default_rng(seed)
    shards = []
    for i, task in enumerate(tasks):
        frames = np.zeros((episodes, steps + 1, size, size, 3), np.uint8)
        for e in range(episodes):
            color = rng.integers(60, 255, 3)
            for t in range(steps + 1):
                y = 4 + (2 * t + 7 * i) % (size - 20)
                frames[e, t, y:y + 16, 8 + 4 * e:24 + 4 * e] = color
        arrays = {"frames": frames, "actions": np.zeros((episodes, steps, 4), np.float32),
                  "rewards": np.zeros((episodes, steps), np.float32), "success": np.ones((episodes, steps), bool),
                  "length": np.full(episodes, steps, np.int32)}
        path = root / shard_file(task, "expert", 0)
        write_npz(path, arrays)
        shards.append({"file": shard_file(task, "expert", 0), "task": task, "policy": "expert", "index": 0,
                       "episodes": episodes, "steps": steps, "lengths": [steps] * episodes,
                       "first_success": [1] * episodes, "bytes": path.stat().st_size, "sha256": sha256_file(path)})
    prompts = {t: dataclasses.asdict(prompts_for(t)) for t in tasks}
    write_manifest(root, {"format": FORMAT, "version": VERSION, "complete": True, "expected_shards": len(tasks),
                          "config": {"tasks": list(tasks), "policies": [{"name": "expert"}]},
                          "prompts": prompts, "shards": shards})


@pytest.fixture(scope="module")
def fvd_setup(tmp_path_factory):
    from a2a_jax.train.indomain import train

    root = tmp_path_factory.mktemp("fvd")
    tasks = ("reach", "door-close", "door-open")
    write_demos(root / "demos", tasks)
    run = root / "indomain"
    cfg = load_config(IndomainTrainConfig, "indomain_tiny", [
        f"out_dir={run}", "steps=1", "model.frames=8", "model.latent_size=8", "sample_every=0", "log_every=1"])
    train(cfg)
    overrides = [f"demos={root / 'demos'}", f"out_dir={root / 'out'}",
                 "methods=[{name: in-domain-only, mode: indomain, indomain: %s}, "
                 "{name: vanilla, mode: vanilla, large: %s, large_kind: indomain}, "
                 "{name: ipa, mode: ipa, indomain: %s, large: %s, large_kind: indomain}]" % (run, run, run, run)]
    return root, overrides


def test_a2a_fvd_writes_the_paper_table_strips_and_resumes(fvd_setup, monkeypatch):
    from a2a_jax.eval import video_quality as vq

    root, overrides = fvd_setup
    logs = []
    assert cli.run(["fvd", "config=fvd_tiny", *overrides]) == 0
    out = root / "out"
    table = json.loads((out / "fvd.json").read_text())
    assert table["note"] == vq.RANDOM_I3D_NOTE
    for kind in ("freeform", "continued"):
        for method in ("in-domain-only", "vanilla", "ipa"):
            for s in ("seen", "unseen"):
                v = table["fvd"][kind][method][s]
                assert np.isfinite(v) and v > 0, (kind, method, s, v)
    md = (out / "fvd.md").read_text()
    header = next(line for line in md.splitlines() if "FVD with Free-form Generation" in line)
    assert [c.strip() for c in header.strip("|").split("|")] == [
        "FVD with Free-form Generation (MetaWorld)", "in-domain-only", "vanilla", "ipa"]
    assert "| Seen " in md and "| Unseen " in md and "FVD with Continued Denoising" in md
    assert (out / "fvd.csv").read_text().splitlines()[0] == "kind,set,in-domain-only,vanilla,ipa"
    from imageio.v2 import imread

    strip = imread(out / "strips" / "ipa_seen.png")
    assert strip.shape == (2 * 3 * 64, 9 * 64, 3)  # 2 clips x (noised, result, truth), 9 frames
    # the ground-truth row is the real clip: its first frame equals the result row's first frame
    np.testing.assert_array_equal(strip[128:192, :64], strip[64:128, :64])

    # a rerun reuses every cell (no generation) and gives the same table
    def no_generation(*a, **k):
        raise AssertionError("resumed run regenerated videos")

    monkeypatch.setattr(vq, "VideoGenerator", no_generation)
    again = vq.run_fvd(load_config(vq.FvdConfig, "fvd_tiny", overrides), log=logs.append)
    assert again == table["fvd"]


def test_a2a_fvd_through_two_ray_workers_equals_one_process(fvd_setup, local_ray):
    """Two methods' continued denoising on a seen and an unseen task (2 real + 4 generated cells)
    through two Ray workers: tables, features and strips byte-equal to ``a2a fvd`` in one process
    that computes as a worker does (a worker's cores; on one, XLA's Eigen threads off: XLA's float32
    rounding depends on its threads)."""
    import os
    import subprocess
    import sys

    from a2a_jax.eval.video_quality import FvdConfig, run_fvd
    from a2a_jax.grid import single_thread_xla_flags, worker_cores

    root, overrides = fvd_setup
    run = root / "indomain"
    over = [*overrides, "kinds=[continued]", "seen_tasks=[reach]", "unseen_tasks=[door-open]", "videos=2",
            "methods=[{name: in-domain-only, mode: indomain, indomain: %s}, "
            "{name: vanilla, mode: vanilla, large: %s, large_kind: indomain}]" % (run, run)]
    cores, flags = worker_cores(2)[0], os.environ.get("XLA_FLAGS", "")
    env = {**os.environ, "PYTHONPATH": str(ROOT), "XLA_FLAGS": single_thread_xla_flags(flags) if len(cores) == 1 else flags}
    code = f"import os, sys; os.sched_setaffinity(0, {cores}); from a2a_jax.cli import main; sys.exit(main(sys.argv[1:]))"
    proc = subprocess.run([sys.executable, "-c", code, "fvd", "config=fvd_tiny", *over, f"out_dir={root / 'fvd_here'}"],
                          env=env, cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    lines = []
    there = run_fvd(load_config(FvdConfig, "fvd_tiny", [*over, f"out_dir={root / 'fvd_ray'}", "ray.workers=2"]),
                    log=lines.append)
    assert there == json.loads((root / "fvd_here" / "fvd.json").read_text())["fvd"]
    assert set(there["continued"]) == {"in-domain-only", "vanilla"}
    files = lambda out: {str(p.relative_to(out)): p.read_bytes() for p in sorted(out.rglob("*"))
                         if p.is_file() and p.name != ".lock"}
    assert len(files(root / "fvd_here")) == 3 + 6 + 4  # tables, features, strips
    assert files(root / "fvd_ray") == files(root / "fvd_here")  # byte for byte
    assert "[fvd] 6 cells on 2 Ray worker(s) (local, 2 CPUs) (0/6 cells done)" in lines


def test_a2a_fvd_refuses_missing_checkpoints_before_any_work(tmp_path):
    from a2a_jax.eval.video_quality import FvdConfig, run_fvd

    cfg = load_config(FvdConfig, "fvd_tiny", [f"demos={tmp_path}", f"out_dir={tmp_path / 'out'}",
                                              "i3d.random_init=false", f"i3d.checkpoint={tmp_path / 'i3d.pt'}",
                                              "methods=[{name: vanilla, mode: vanilla, large: %s, large_kind: indomain}]"
                                              % (tmp_path / "nothing")])
    with pytest.raises(FileNotFoundError, match=r"large model indomain .*nothing.* not found"):
        run_fvd(cfg)
    cfg = dataclasses.replace(cfg, methods=())
    with pytest.raises(Exception, match="methods need distinct names"):
        run_fvd(cfg)
    from a2a_jax.eval.plan_success import PlanMethod

    cfg = dataclasses.replace(cfg, methods=(PlanMethod("x", "indomain", indomain=str(tmp_path)),))
    with pytest.raises(FileNotFoundError, match=r"in-domain run"):
        run_fvd(cfg)
    assert not (tmp_path / "out").exists()


def test_a2a_fvd_names_a_missing_i3d_checkpoint(fvd_setup):
    from a2a_jax.eval.video_quality import FvdConfig, run_fvd

    root, overrides = fvd_setup
    cfg = load_config(FvdConfig, "fvd_tiny", [*overrides, f"out_dir={root / 'out2'}", "i3d.random_init=false",
                                              f"i3d.checkpoint={root / 'no' / 'i3d_torchscript.pt'}"])
    with pytest.raises(FileNotFoundError, match=r"I3D checkpoint .*no/i3d_torchscript.pt.* does not exist"):
        run_fvd(cfg)
    assert not (root / "out2").exists()


def test_a2a_fvd_through_the_tiny_animatediff_port(fvd_setup, tmp_path):
    """ipa with the real port (tiny SD 1.5 + MotionAdapter + SparseCtrl saved and loaded from disk):
    torch UNet over DLPack, the SD VAE as codec, frame 0 conditioned through the ControlNet."""
    pytest.importorskip("diffusers")
    torch = pytest.importorskip("torch")
    torch.set_num_threads(1)
    import yaml

    from a2a_jax.eval.video_quality import FvdConfig, run_fvd
    from ports.tiny_checkpoints import build_tiny_animatediff

    root, _ = fvd_setup
    fields = build_tiny_animatediff(tmp_path / "ad", controlnet=True)
    large = tmp_path / "animatediff.yaml"
    large.write_text(yaml.safe_dump({**fields, "dtype": "float32", "device": "cpu", "latent_size": 8, "num_frames": 9}))
    write_demos(tmp_path / "demos", ("reach",), size=16)  # the tiny VAE's factor is 2: 16 px -> 8x8 latents
    cfg = load_config(FvdConfig, "fvd_tiny", [
        f"demos={tmp_path / 'demos'}", f"out_dir={tmp_path / 'out'}", "seen_tasks=[reach]", "unseen_tasks=[]",
        "codec=animatediff", "videos=2",
        "methods=[{name: ipa, mode: ipa, indomain: %s, large: %s}]" % (root / "indomain", large)])
    table = run_fvd(cfg, log=lambda m: None)
    for kind in ("freeform", "continued"):
        assert set(table[kind]["ipa"]) == {"seen"} and np.isfinite(table[kind]["ipa"]["seen"])
    strip = __import__("imageio").v2.imread(tmp_path / "out" / "strips" / "ipa_seen.png")
    assert strip.shape == (2 * 3 * 16, 9 * 16, 3)


def test_a2a_fvd_continued_denoising_runs_16_frames_through_8_frame_models(fvd_setup, tmp_path):
    """The paper's continued-denoising length (16) over an in-domain run trained on 8 frames: the
    same weights run over 15 frames behind the real first one; real and generated clips are 16 long."""
    from imageio.v2 import imread

    from a2a_jax.eval.plan_success import indomain_plan_model
    from a2a_jax.eval.video_quality import FvdConfig, run_fvd

    root, overrides = fvd_setup
    run = root / "indomain"
    wide, own = indomain_plan_model(str(run), frames=15), indomain_plan_model(str(run))
    assert (wide.score.num_frames, own.score.num_frames) == (15, 8)
    x, t = jax.random.normal(jax.random.key(0), (1, 15, 8, 8, 4)), jnp.array([500])
    cond = own.cond(jnp.zeros((1, 8, 8, 4)), ("reach",))
    eps15 = np.asarray(wide.score.pair_fn(x, t, cond)[0])
    assert eps15.shape == (1, 15, 8, 8, 4) and np.isfinite(eps15).all() and eps15.std() > 0.1
    with pytest.raises(ValueError, match=r"x_t must be \(B, F, h, w, C\) = \(B, 8,"):
        own.score.pair_fn(x, t, cond)  # the run's own 8-frame model refuses 15 frames
    write_demos(tmp_path / "demos", ("reach", "door-open"), steps=16)
    cfg = load_config(FvdConfig, "fvd_tiny", [*overrides, f"demos={tmp_path / 'demos'}", f"out_dir={tmp_path / 'out'}",
                                              "kinds=[continued]", "continued.frames=16", "seen_tasks=[reach]",
                                              "unseen_tasks=[door-open]", "videos=2"])
    table = run_fvd(cfg, log=lambda m: None)
    assert all(np.isfinite(table["continued"][m][s]) for m in ("in-domain-only", "ipa") for s in ("seen", "unseen"))
    assert imread(tmp_path / "out" / "strips" / "ipa_seen.png").shape == (2 * 3 * 64, 16 * 64, 3)
    feats = np.load(tmp_path / "out" / "features" / "real_seen_16f.npz")["features"]
    assert feats.shape[0] == 2
    bad = load_config(FvdConfig, "fvd_tiny", [*overrides, "continued.frames=8"])
    with pytest.raises(Exception, match="continued.frames >= 9"):
        run_fvd(bad)
