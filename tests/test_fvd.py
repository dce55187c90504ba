"""FVD: the Fréchet distance against SciPy, the Flax I3D against a torch I3D through the converter,
preprocessing against torch's resize, and FVD's behaviour on tiny random-weight I3Ds."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from a2a_jax.eval.fvd import feature_stats, frechet_distance, fvd_from_features
from a2a_jax.models.i3d import I3D, I3DConfig, extract_features, feature_fn, init_i3d_params, preprocess_videos

TINY = I3DConfig(resolution=32, width_divisor=16)


def scipy_frechet(fa, fb):
    """StyleGAN-V's reference formula (scipy.linalg.sqrtm, real part)."""
    from scipy.linalg import sqrtm

    mu_a, mu_b = fa.mean(0), fb.mean(0)
    sa, sb = np.cov(fa, rowvar=False), np.cov(fb, rowvar=False)
    s = sqrtm(sa @ sb)
    return float(np.real(np.sum((mu_a - mu_b) ** 2) + np.trace(sa + sb - 2 * s)))


@pytest.mark.parametrize("n,d", [(300, 20), (40, 64)])
def test_frechet_distance_equals_scipy_sqrtm_reference(n, d):
    rng = np.random.default_rng(n)
    mix = rng.normal(size=(d, d))
    fa = rng.normal(size=(n, d)) @ mix
    fb = rng.normal(size=(n + 7, d)) @ (mix + 0.3 * rng.normal(size=(d, d))) + 0.5
    ours, ref = fvd_from_features(fa, fb), scipy_frechet(fa, fb)
    assert ours > 1.0
    # singular covariances (n < d): sqrtm's result carries round-off of the rank-deficient part
    assert ours == pytest.approx(ref, rel=1e-9 if n > d else 1e-5)
    # itself: 0 up to float64 round-off (singular covariances: sqrt of ~1e-13 eigenvalues)
    assert fvd_from_features(fa, fa) == pytest.approx(0.0, abs=1e-7 * np.trace(np.cov(fa, rowvar=False)))


def test_frechet_distance_of_known_gaussians():
    # diagonal covariances: FD = |dμ|² + Σ (sqrt(a) - sqrt(b))²
    a = feature_stats(np.zeros((2, 3)))
    a = type(a)(np.zeros(3), np.diag([1.0, 4.0, 9.0]), 100)
    b = type(a)(np.array([1.0, 0.0, 2.0]), np.diag([4.0, 4.0, 1.0]), 100)
    assert frechet_distance(a, b) == pytest.approx(5.0 + 1.0 + 0.0 + 4.0, rel=1e-12)


def test_bad_features_are_refused():
    with pytest.raises(ValueError, match="N >= 2"):
        feature_stats(np.zeros((1, 4)))
    with pytest.raises(ValueError, match="non-finite"):
        feature_stats(np.array([[0.0, np.nan], [1.0, 2.0]]))
    with pytest.raises(ValueError, match="feature sizes differ: 4 vs 5"):
        fvd_from_features(np.random.rand(5, 4), np.random.rand(5, 5))


# ------------------------------------------------------------------------------------ I3D


def _torch_features(model, x):
    import torch

    with torch.no_grad():
        return model(torch.from_numpy(np.ascontiguousarray(x.transpose(0, 4, 1, 2, 3)))).numpy()


@pytest.mark.parametrize("cfg,frames,classes", [(TINY, 10, 400), (I3DConfig(resolution=48, width_divisor=8), 9, 37)])
def test_converted_torch_i3d_gives_the_same_features(tmp_path, cfg, frames, classes):
    torch = pytest.importorskip("torch")
    from ports.i3d import load_i3d, torch_i3d

    cfg = I3DConfig(num_classes=classes, resolution=cfg.resolution, width_divisor=cfg.width_divisor)
    ref = torch_i3d(cfg, seed=0)
    torch.save(ref.state_dict(), tmp_path / "rgb_imagenet.pt")
    model, params = load_i3d(tmp_path / "rgb_imagenet.pt", cfg)
    x = np.random.default_rng(1).uniform(-1, 1, (3, frames, cfg.resolution, cfg.resolution, 3)).astype(np.float32)
    want = _torch_features(ref, x)
    got = np.asarray(jax.jit(model.apply)({"params": params}, jnp.asarray(x)))
    assert got.shape == (3, classes)
    assert np.abs(want).max() > 1e-2 and np.abs(want[0] - want[1]).max() > 1e-3  # features depend on the input
    np.testing.assert_allclose(got, want, atol=1e-4 * np.abs(want).max(), rtol=1e-4)


def test_torchscript_checkpoint_loads_through_the_same_map(tmp_path):
    torch = pytest.importorskip("torch")
    from ports.i3d import is_torchscript, load_i3d, torch_i3d

    ref = torch_i3d(TINY, seed=2)
    x = np.random.default_rng(3).uniform(-1, 1, (2, 9, 32, 32, 3)).astype(np.float32)
    traced = torch.jit.trace(ref, torch.from_numpy(x.transpose(0, 4, 1, 2, 3).copy()))
    traced.save(str(tmp_path / "i3d_torchscript.pt"))
    torch.save(ref.state_dict(), tmp_path / "plain.pt")
    assert is_torchscript(tmp_path / "i3d_torchscript.pt") and not is_torchscript(tmp_path / "plain.pt")
    model, params = load_i3d(tmp_path / "i3d_torchscript.pt", TINY)
    want = _torch_features(ref, x)
    np.testing.assert_allclose(np.asarray(jax.jit(model.apply)({"params": params}, jnp.asarray(x))), want,
                               atol=1e-4 * np.abs(want).max(), rtol=1e-4)


def test_missing_or_mismatched_checkpoint_gives_clear_errors(tmp_path):
    pytest.importorskip("torch")
    from ports.i3d import convert_state_dict, load_i3d, torch_i3d

    missing = tmp_path / "nowhere" / "rgb_imagenet.pt"
    with pytest.raises(FileNotFoundError, match=r"I3D checkpoint .*nowhere/rgb_imagenet.pt.* does not exist"):
        load_i3d(missing, TINY)
    state = {k: v.numpy() for k, v in torch_i3d(TINY).state_dict().items()}
    with pytest.raises(ValueError, match=r"wrongly shaped .*Conv3d_1a_7x7.conv3d.weight"):
        convert_state_dict(state, I3DConfig(resolution=32, width_divisor=8))
    renamed = {k.replace("Mixed_4c", "mixed_4c"): v for k, v in state.items()}
    with pytest.raises(ValueError, match=r"missing .*Mixed_4c.*not in the pytorch-i3d layout .*mixed_4c"):
        convert_state_dict(renamed, TINY)


def test_i3d_refuses_short_or_wrongly_sized_videos():
    model = I3D(TINY)
    params = init_i3d_params(model, jax.random.key(0))
    with pytest.raises(ValueError, match="at least 9 frames"):
        jax.eval_shape(model.apply, {"params": params}, jnp.zeros((1, 8, 32, 32, 3)))
    with pytest.raises(ValueError, match=r"\(B, T, 32, 32, 3\)"):
        jax.eval_shape(model.apply, {"params": params}, jnp.zeros((1, 9, 64, 64, 3)))


def test_preprocessing_matches_stylegan_v_resize_crop_and_scale():
    torch = pytest.importorskip("torch")
    F = torch.nn.functional
    rng = np.random.default_rng(4)
    for shape, res in [((2, 3, 40, 56, 3), 32), ((1, 2, 64, 64, 3), 24), ((1, 2, 20, 20, 3), 32)]:
        videos = rng.integers(0, 256, shape).astype(np.uint8)
        B, T, H, W, _ = shape
        x = torch.from_numpy(videos).permute(0, 4, 1, 2, 3).float() / 255.0  # BCTHW in [0, 1]
        scale = res / min(H, W)
        size = (res, int(np.ceil(W * scale))) if H < W else (int(np.ceil(H * scale)), res)
        ref = torch.stack([F.interpolate(v, size=size, mode="bilinear", align_corners=False) for v in x])
        top, left = (ref.shape[3] - res) // 2, (ref.shape[4] - res) // 2
        ref = ((ref[..., top:top + res, left:left + res] - 0.5) * 2).permute(0, 2, 3, 4, 1).numpy()
        got = np.asarray(preprocess_videos(jnp.asarray(videos), res))
        assert got.shape == (B, T, res, res, 3)
        np.testing.assert_allclose(got, ref, atol=2e-5)


# ------------------------------------------------------------------------------ FVD behaviour


def _blob_videos(n, seed, frames=9, size=32):
    """Smooth coloured blobs moving across a grey background: uint8 (n, frames, size, size, 3)."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[:size, :size]
    start = rng.uniform(6, size - 6, (n, 2))
    vel = rng.uniform(-1.5, 1.5, (n, 2))
    color = rng.uniform(0, 255, (n, 3))
    t = np.arange(frames)
    cy = start[:, None, 0] + vel[:, None, 0] * t
    cx = start[:, None, 1] + vel[:, None, 1] * t
    d2 = (yy - cy[..., None, None]) ** 2 + (xx - cx[..., None, None]) ** 2
    blob = np.exp(-d2 / 18.0)[..., None]
    return np.clip(128 * (1 - blob) + blob * color[:, None, None, None], 0, 255).astype(np.uint8)


def test_fvd_is_zero_on_itself_and_grows_with_noise():
    model = I3D(TINY)
    fn = feature_fn(model, init_i3d_params(model, jax.random.key(0)))
    real = _blob_videos(32, seed=0)
    feats = extract_features(fn, real, batch_size=16)
    assert feats.shape == (32, 400) and feats.dtype == np.float64
    spread = np.trace(np.cov(feats, rowvar=False))
    assert spread > 1e-3  # features depend on the video
    # batching does not change features (a padded last batch included)
    np.testing.assert_allclose(extract_features(fn, real[:20], batch_size=16), feats[:20], rtol=1e-5, atol=1e-6)
    assert fvd_from_features(feats, feats) == pytest.approx(0.0, abs=1e-5 * spread)  # N < D: sqrt(eps) round-off
    noise = np.random.default_rng(1).normal(size=real.shape)
    scores = []
    for sigma in (8.0, 24.0, 64.0):
        noisy = np.clip(real + sigma * noise, 0, 255).astype(np.uint8)
        scores.append(fvd_from_features(feats, extract_features(fn, noisy, batch_size=16)))
    assert 1e-3 * spread < scores[0] < scores[1] < scores[2], scores
    # another draw of the same distribution is closer than the most noised set
    other = fvd_from_features(feats, extract_features(fn, _blob_videos(32, seed=5), batch_size=16))
    assert 0 < other < scores[-1]


@pytest.mark.slow
def test_published_size_i3d_converts_exactly(tmp_path):
    """The full network (224 px, published widths, 400 logits) on 16-frame videos, as FVD runs it."""
    torch = pytest.importorskip("torch")
    from ports.i3d import load_i3d, torch_i3d

    ref = torch_i3d(I3DConfig(), seed=0)
    torch.save(ref.state_dict(), tmp_path / "rgb_imagenet.pt")
    model, params = load_i3d(tmp_path / "rgb_imagenet.pt")
    arrays = {k: v for k, v in ref.state_dict().items() if not k.endswith("num_batches_tracked")}
    assert sum(p.size for p in jax.tree.leaves(params)) == sum(v.numel() for v in arrays.values())  # every array placed
    x = np.random.default_rng(5).uniform(-1, 1, (2, 16, 224, 224, 3)).astype(np.float32)
    want = _torch_features(ref, x)
    got = np.asarray(jax.jit(model.apply)({"params": params}, jnp.asarray(x)))
    np.testing.assert_allclose(got, want, atol=1e-4 * np.abs(want).max(), rtol=1e-4)
