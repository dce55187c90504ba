"""Fréchet distance between feature sets, in float64 (FVD when the features are I3D logits).

``FD = |μ_a − μ_b|² + tr(Σ_a + Σ_b − 2 (Σ_a Σ_b)^{1/2})`` with sample means and unbiased
covariances (``np.cov``, as StyleGAN-V / common_metrics_on_video_quality). The trace of the
matrix square root is computed from eigenvalues: ``tr((Σ_a Σ_b)^{1/2}) = Σ_i sqrt(λ_i)`` with λ
the eigenvalues of the symmetric PSD ``Σ_a^{1/2} Σ_b Σ_a^{1/2}`` (same spectrum as Σ_a Σ_b), which
stays real and stable when the covariances are singular (fewer videos than feature dimensions),
where ``scipy.linalg.sqrtm`` needs its imaginary part discarded.
"""

from __future__ import annotations

import dataclasses

import numpy as np


@dataclasses.dataclass(frozen=True)
class FeatureStats:
    """``mean`` (D,) and ``cov`` (D, D) float64 of ``count`` feature vectors."""

    mean: np.ndarray
    cov: np.ndarray
    count: int


def feature_stats(features: np.ndarray) -> FeatureStats:
    """(N, D) features, N >= 2 -> mean and unbiased covariance in float64."""
    f = np.asarray(features, np.float64)
    if f.ndim != 2 or f.shape[0] < 2:
        raise ValueError(f"features must be (N >= 2, D), got {f.shape}")
    if not np.isfinite(f).all():
        raise ValueError(f"features hold {int((~np.isfinite(f)).sum())} non-finite values")
    return FeatureStats(f.mean(axis=0), np.cov(f, rowvar=False), f.shape[0])


def _psd_eig(m: np.ndarray, vectors: bool = False):
    """Eigen-decomposition of the symmetric PSD ``m``; eigenvalues under its numerical rank's
    threshold (``D · eps · λ_max``, as ``np.linalg.matrix_rank``) are set to 0, not left as ±round-off."""
    m = (m + m.T) / 2
    w, v = np.linalg.eigh(m) if vectors else (np.linalg.eigvalsh(m), None)
    w = np.where(w > len(m) * np.finfo(np.float64).eps * max(w.max(), 0.0), w, 0.0)
    return w, v


def frechet_distance(a: FeatureStats, b: FeatureStats) -> float:
    """Fréchet distance between the Gaussians fitted to two feature sets (float64)."""
    if a.mean.shape != b.mean.shape:
        raise ValueError(f"feature sizes differ: {a.mean.shape[0]} vs {b.mean.shape[0]}")
    w, v = _psd_eig(a.cov, vectors=True)
    root_a = (v * np.sqrt(w)) @ v.T
    trace_sqrt = np.sqrt(_psd_eig(root_a @ b.cov @ root_a)[0]).sum()
    return float(np.sum((a.mean - b.mean) ** 2) + np.trace(a.cov) + np.trace(b.cov) - 2.0 * trace_sqrt)


def fvd_from_features(features_a: np.ndarray, features_b: np.ndarray) -> float:
    """FVD of two sets of I3D features (N_a, D), (N_b, D)."""
    return frechet_distance(feature_stats(features_a), feature_stats(features_b))
