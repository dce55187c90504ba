"""Policy discrimination with a fake ε model that knows what a text-aligned video looks like
(frames constant in space): its grid ranks a synthetic expert above a random video, the same
through two Ray workers as in one process."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from a2a_jax.config import load_config
from a2a_jax.diffusion.schedule import make_schedule
from a2a_jax.rewards.discriminate import DiscriminateConfig, Setting, discriminate, discrimination_grid, grid_table
from a2a_jax.rewards.source import RewardSource
from a2a_jax.rewards.tadpole import RewardModel, TadpoleConfig

SCHEDULE = make_schedule()


def fake_pair(x_t, t, cond):
    """ε(·|text): the noise if x0 were the spatial mean of each frame; ε(·): the noise if x0 were 0."""
    a = SCHEDULE.alphas_cumprod[t][:, None, None, None, None]
    eps_c = (x_t - jnp.mean(x_t, axis=(2, 3), keepdims=True)) / jnp.sqrt(1 - a)
    eps_u = x_t / jnp.sqrt(1 - a)
    return eps_c, eps_u


MODEL = RewardModel(fake_pair, SCHEDULE, True, lambda prev: {})


def synthetic_videos(frames=33, hw=8, seed=0):
    rng = np.random.default_rng(seed)
    level = np.sin(np.arange(frames) / 4.0)[:, None, None, None] * np.array([1.0, -0.5, 0.8, 0.3])
    expert = np.broadcast_to(level, (frames, hw, hw, 4)).astype(np.float32)
    poor = rng.standard_normal((frames, hw, hw, 4)).astype(np.float32)
    return jnp.asarray(expert), jnp.asarray(poor)


def test_grid_ranks_expert_above_random_video():
    expert, poor = synthetic_videos()
    settings = [Setting(c, s, n) for c in (4, 8) for s in (2, 4) for n in (300, 700)]
    rows = discrimination_grid(MODEL, TadpoleConfig(alignment_scale=10.0, recon_scale=10.0), expert, poor, settings,
                               jax.random.key(0), repeats=2)
    assert len(rows) == len(settings)
    assert all(r["margin"] > 0.05 for r in rows), rows
    by = {(r["context_window"], r["stride"], r["noise_level"]): r["margin"] for r in rows}
    assert all(by[(c, s, 300)] > by[(c, s, 700)] for c in (4, 8) for s in (2, 4))  # less noise, clearer margin
    swapped = discrimination_grid(MODEL, TadpoleConfig(alignment_scale=10.0, recon_scale=10.0), poor, expert,
                                  settings, jax.random.key(0), repeats=2)
    assert all(r["margin"] < 0 for r in swapped)
    table = grid_table(rows)
    assert table.count("\n") == len(rows) + 1 and "yes" in table and "no" not in table.split("\n", 2)[2]


def test_grid_skips_settings_the_model_cannot_score():
    expert, poor = synthetic_videos(frames=6)
    frames8 = RewardModel(fake_pair, SCHEDULE, True, lambda prev: {}, frames=4)
    rows = discrimination_grid(frames8, TadpoleConfig(), expert, poor, [Setting(4, 2, 500), Setting(8, 2, 500)],
                               jax.random.key(0), repeats=1)
    assert [r["context_window"] for r in rows] == [4]
    with pytest.raises(ValueError, match="no setting"):
        discrimination_grid(frames8, TadpoleConfig(), expert, poor, [Setting(8, 2, 500)], jax.random.key(0))


def write_videos(root):
    """videos.npz under ``root``: a smoothly shaded expert and a random poor video, (25, 16, 16, 3) uint8."""
    rng = np.random.default_rng(1)
    shade = (127 + 100 * np.sin(np.arange(25) / 3.0)).astype(np.uint8)
    expert = np.broadcast_to(shade[:, None, None, None], (25, 16, 16, 3)).copy()
    poor = rng.integers(0, 256, (25, 16, 16, 3), dtype=np.uint8)
    np.savez(root / "videos.npz", expert=expert, poor=poor)
    return expert, poor


def encode(frames):
    """(B, 16, 16, 3) -> (B, 8, 8, 4): 2x2 pooling, RGB + luminance."""
    x = jnp.asarray(frames, jnp.float32).reshape(-1, 8, 2, 8, 2, 3).mean((2, 4)) / 127.5 - 1.0
    return jnp.concatenate([x, x.mean(-1, keepdims=True)], -1)


def test_discriminate_end_to_end_from_video_file(tmp_path):
    expert, poor = write_videos(tmp_path)
    cfg = load_config(DiscriminateConfig, "discriminate_tiny", [f"videos={tmp_path / 'videos.npz'}",
                                                                f"out={tmp_path / 'grid.md'}"])
    rows = discriminate(cfg, RewardSource(MODEL, encode))
    assert len(rows) == len(cfg.context_windows) * len(cfg.strides) * len(cfg.noise_levels)
    assert all(r["margin"] > 0 for r in rows)
    assert "expert ranked first" in (tmp_path / "grid.md").read_text()
    np.savez(tmp_path / "bad.npz", expert=expert)
    with pytest.raises(ValueError, match="lacks"):
        discriminate(load_config(DiscriminateConfig, "discriminate_tiny", [f"videos={tmp_path / 'bad.npz'}"]),
                     RewardSource(MODEL, encode))


def test_discriminate_through_two_ray_workers_equals_one_process(local_ray, tmp_path):
    write_videos(tmp_path)
    tiny = lambda out, *over: load_config(DiscriminateConfig, "discriminate_tiny", [
        f"videos={tmp_path / 'videos.npz'}", f"out={tmp_path / out}", *over])
    here = discriminate(tiny("here.md"), RewardSource(MODEL, encode), log=lambda s: None)
    lines = []
    there = discriminate(tiny("ray.md", "ray.workers=2"), RewardSource(MODEL, encode), log=lines.append)
    assert there == here and len(here) == 8
    assert (tmp_path / "ray.md").read_bytes() == (tmp_path / "here.md").read_bytes()
    assert "[discriminate] 8 cells on 2 Ray worker(s) (local, 2 CPUs) (0/8 cells done)" in lines
