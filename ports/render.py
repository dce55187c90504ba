"""Batched RGB rendering of MJX states on the host with ``mujoco.Renderer`` (EGL on a GPU
machine or with Mesa, OSMesa elsewhere; ``MUJOCO_GL`` must be set before mujoco renders).

The renderer draws the *original* visual model (the MJX physics model only simplifies
collision geometry; body/site/joint ids are shared), so frames look exactly as metaworld's.
"""

from __future__ import annotations

import dataclasses
import os

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from a2a_jax.config import ConfigError, setting  # noqa: E402

_FAST_OFF = (mujoco.mjtRndFlag.mjRND_SHADOW, mujoco.mjtRndFlag.mjRND_REFLECTION, mujoco.mjtRndFlag.mjRND_SKYBOX)


@dataclasses.dataclass(frozen=True)
class RenderConfig:
    height: int = setting(128, min=1)  # frame height (px)
    width: int = setting(128, min=1)  # frame width (px)
    camera: str = "corner2"  # camera name in the model ("": the env's default view)
    camera_pos: tuple[float, ...] | None = (0.75, 0.075, 0.7)  # official Adapt2Act move of corner2
    fast: bool = False  # shadows, reflections, skybox and anti-aliasing off (~10x faster on CPU)
    # metaworld's render() (= a raw mujoco.Renderer) shows the corner cameras upside down; the
    # video models want upright frames. False reproduces metaworld's render() exactly.
    flip_vertical: bool = True
    # procedural sky and grass (ports.textures) instead of the model's own textures (DMC scenes)
    natural_look: bool = False
    # the corpus domain's recolouring and lighting (ports.textures.apply_web_look)
    web_look: bool = False


class HostRenderer:
    """``render(qpos (B,nq), mocap_pos (B,nm,3), mocap_quat (B,nm,4), body_pos (B,nbody,3) | None,
    site_pos (B,nsite,3) | None) -> uint8 (B, H, W, 3)``, one env after another."""

    def __init__(self, model: mujoco.MjModel, config: RenderConfig = RenderConfig()):
        self.config, self.model = config, model
        cameras = [model.camera(i).name for i in range(model.ncam)]
        if config.camera and config.camera not in cameras:
            raise ConfigError(f"camera {config.camera!r} is not in this scene (its cameras: {cameras}); name one of them, "
                              "or '' for the env's own view (e.g. reward.frames.camera='' for DMC tasks)")
        if config.camera_pos is not None:
            model.cam_pos[model.camera(config.camera).id] = np.asarray(config.camera_pos)
        if config.fast:
            model.vis.quality.offsamples = 0
        if config.natural_look:
            from ports.textures import apply_natural_look

            apply_natural_look(model)
        if config.web_look:
            from ports.textures import apply_web_look

            apply_web_look(model)
        model.vis.global_.offheight = max(model.vis.global_.offheight, config.height)
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, config.width)
        self._base_body_pos = model.body_pos.copy()
        self._base_site_pos = model.site_pos.copy()
        self.data = mujoco.MjData(model)
        self.renderer = mujoco.Renderer(model, config.height, config.width)

    def render_one(self, qpos, mocap_pos, mocap_quat, body_pos=None, site_pos=None, camera=None) -> np.ndarray:
        """One frame; ``camera`` (a camera name or a ``mujoco.MjvCamera``) replaces ``config.camera``."""
        model, data = self.model, self.data
        model.body_pos[:] = self._base_body_pos if body_pos is None else body_pos
        model.site_pos[:] = self._base_site_pos if site_pos is None else site_pos
        data.qpos[:], data.mocap_pos[:], data.mocap_quat[:] = qpos, mocap_pos, mocap_quat
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)  # subtree centres of mass: tracking cameras follow them
        mujoco.mj_camlight(model, data)
        self.renderer.update_scene(data, camera=self.config.camera if camera is None else camera)
        if self.config.fast:
            for flag in _FAST_OFF:
                self.renderer.scene.flags[flag] = 0
        image = self.renderer.render()
        return image[::-1].copy() if self.config.flip_vertical else image

    def render(self, qpos, mocap_pos, mocap_quat, body_pos=None, site_pos=None) -> np.ndarray:
        qpos = np.asarray(qpos, np.float64)
        per_env = lambda x, i: None if x is None else np.asarray(x[i], np.float64)
        return np.stack([self.render_one(qpos[i], np.asarray(mocap_pos[i]), np.asarray(mocap_quat[i]),
                                         per_env(body_pos, i), per_env(site_pos, i))
                         for i in range(qpos.shape[0])])
