"""Per-episode views of a "web-like" MetaWorld corpus (``a2a collect config=collect_corpus_web``):
each episode's camera, look and action noise, a deterministic function of (seed, task, episode
index), and the rule that keeps every view away from the in-domain one.

* **Camera**: one of metaworld's named cameras (:data:`CORPUS_CAMERAS`: all but ``corner2``, the
  in-domain camera once moved, and ``corner4``, which sits exactly at the moved pose) or, with
  probability ``random_poses``, a free camera looking at the table centre (jittered) from a
  random azimuth, elevation and distance. A random pose is redrawn while it is near the
  in-domain view (:func:`near_indomain`).
* **Look**: one of the named recolourings / relightings of :data:`ports.textures.LOOKS` (none is
  the in-domain look: the model's own colours and lights).
* **Action noise**: Gaussian noise of a standard deviation drawn from ``noise_scales`` added to
  the scripted expert's action (clipped to [-1, 1]), so not every clip is a perfect expert.

The in-domain view is :data:`INDOMAIN_POS` looking along :data:`INDOMAIN_DIR` (corner2 moved to
[0.75, 0.075, 0.7], the official Adapt2Act camera). A camera is *near* it when its viewing
direction is within ``cone_deg`` of the in-domain one or its position is within
``min_distance`` m of the in-domain position.
"""

from __future__ import annotations

import dataclasses
import zlib

import numpy as np

from a2a_jax.config import ConfigError, setting

INDOMAIN_POS = np.array([0.75, 0.075, 0.7])
INDOMAIN_DIR = np.array([-0.74570521, 0.4582421, -0.48367129])  # corner2's optical axis (-z of its frame)
CORPUS_CAMERAS = ("topview", "corner", "corner3", "behindGripper", "gripperPOV")


@dataclasses.dataclass(frozen=True)
class ViewsConfig:
    """Per-episode views of a ``source: reference`` collection; off (every episode rendered as
    ``render`` says) while ``looks`` is empty."""

    looks: tuple[str, ...] = ()  # names in ports.textures.LOOKS, drawn uniformly per episode
    cameras: tuple[str, ...] = ()  # named cameras drawn uniformly (subset of CORPUS_CAMERAS)
    random_poses: float = setting(0.0, min=0, max=1)  # probability of a random free camera instead (1 if no cameras)
    lookat: tuple[float, float, float] = (0.0, 0.6, 0.05)  # the table centre the free cameras look at
    lookat_jitter: float = setting(0.05, min=0)  # +- m per axis
    azimuth: tuple[float, float] = (0.0, 360.0)  # degrees (mujoco's free camera)
    elevation: tuple[float, float] = (-70.0, -15.0)  # degrees, negative looks down
    distance: tuple[float, float] = (0.9, 1.8)  # m from the look-at point
    cone_deg: float = setting(25.0, min=0, max=180)  # no view direction this close to the in-domain one
    min_distance: float = setting(0.2, min=0)  # m: no camera this close to the in-domain position
    noise_scales: tuple[float, ...] = (0.0,)  # per-episode std of the Gaussian action noise, drawn uniformly

    @property
    def enabled(self) -> bool:
        return bool(self.looks)


@dataclasses.dataclass(frozen=True)
class View:
    """One episode's view: a named ``camera`` or ("") a free camera (``lookat``, ``distance``,
    ``azimuth``, ``elevation``), its ``look`` and action ``noise`` std."""

    look: str
    noise: float
    camera: str = ""
    lookat: tuple[float, float, float] = (0.0, 0.0, 0.0)
    distance: float = 0.0
    azimuth: float = 0.0
    elevation: float = 0.0


def validate_views(cfg: ViewsConfig) -> None:
    """ConfigError naming the first bad value of ``cfg``."""
    from ports.textures import LOOKS

    if not cfg.enabled:
        return
    unknown = [name for name in cfg.looks if name not in LOOKS]
    if unknown:
        raise ConfigError(f"views.looks: unknown look(s) {unknown}; choose from {sorted(LOOKS)}")
    cams = [c for c in cfg.cameras if c not in CORPUS_CAMERAS]
    if cams:
        raise ConfigError(f"views.cameras: {cams} not allowed (corner2 / corner4 are the in-domain view); "
                          f"choose from {list(CORPUS_CAMERAS)}")
    if not cfg.cameras and cfg.random_poses <= 0:
        raise ConfigError("views: give views.cameras or views.random_poses > 0")
    for key in ("azimuth", "elevation", "distance"):
        lo, hi = getattr(cfg, key)
        if lo > hi:
            raise ConfigError(f"views.{key} must be (low, high), got {(lo, hi)}")
    if cfg.distance[0] <= 0 or not cfg.noise_scales or min(cfg.noise_scales) < 0:
        raise ConfigError("views.distance must be > 0 and views.noise_scales a non-empty list of stds >= 0")


def free_pose(lookat, distance: float, azimuth: float, elevation: float) -> tuple[np.ndarray, np.ndarray]:
    """(position, unit viewing direction) of mujoco's free camera with these parameters."""
    az, el = np.radians(azimuth), np.radians(elevation)
    forward = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    return np.asarray(lookat, np.float64) - distance * forward, forward


def near_indomain(pos, direction, cone_deg: float, min_distance: float) -> np.ndarray:
    """(...,) bool: camera poses (position (..., 3), viewing direction (..., 3)) near the in-domain view."""
    d = np.asarray(direction, np.float64)
    cos = (d @ INDOMAIN_DIR) / np.linalg.norm(d, axis=-1)
    close = np.linalg.norm(np.asarray(pos, np.float64) - INDOMAIN_POS, axis=-1) < min_distance
    return (cos > np.cos(np.radians(cone_deg))) | close


def episode_view(cfg: ViewsConfig, task: str, episode: int, seed: int) -> View:
    """The view of episode ``episode`` of ``task`` in a collection with seed ``seed``."""
    rng = np.random.default_rng([seed % 2**32, zlib.crc32(task.encode()), episode])
    look = cfg.looks[int(rng.integers(len(cfg.looks)))]
    noise = float(cfg.noise_scales[int(rng.integers(len(cfg.noise_scales)))])
    if cfg.cameras and rng.random() >= cfg.random_poses:
        return View(look, noise, camera=cfg.cameras[int(rng.integers(len(cfg.cameras)))])
    for _ in range(1000):
        lookat = tuple(float(x) for x in np.asarray(cfg.lookat) + rng.uniform(-1, 1, 3) * cfg.lookat_jitter)
        view = View(look, noise, "", lookat, float(rng.uniform(*cfg.distance)), float(rng.uniform(*cfg.azimuth)),
                    float(rng.uniform(*cfg.elevation)))
        if not near_indomain(*free_pose(view.lookat, view.distance, view.azimuth, view.elevation),
                             cfg.cone_deg, cfg.min_distance):
            return view
    raise ConfigError("views: no random pose outside the in-domain cone in 1000 draws; widen views.azimuth / "
                      "elevation / distance or narrow views.cone_deg")
