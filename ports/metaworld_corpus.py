"""MetaWorld's reference v3 envs and scripted policies (CPU MuJoCo) as a batched episode source
for ``a2a collect`` (``source: reference``): any of the 50 v3 tasks, e.g. the "web" corpus of
the stand-in prior (``configs/collect_corpus.yaml``).

:class:`ReferenceEnvs` steps ``n`` goal-hidden reference envs one after another on the host and
keeps their state in a :class:`ReferenceState` of numpy arrays (leading env axis), which is
what :func:`a2a_jax.data.collect.run_episodes` records and renders. Env ``j`` of a reset with
key ``k`` draws its object and goal positions from ``env.seed(s + j)``, ``s`` a 31-bit integer
drawn from ``k``: the same key gives the same episodes. The policy is metaworld's scripted one
(shown the true goal, clipped to [-1, 1]: :func:`ports.metaworld_ref.reference_expert_action`),
a host function, so ``run_episodes`` must not jit it. With ``action_repeat`` k one step holds
the action for k env steps (reward summed, success of the last), so episodes are recorded at
every k-th env step.

With per-episode views (:meth:`ReferenceEnvs.set_views`, a list of :class:`ports.corpus_views.View`,
env ``j`` shows view ``j``), env ``j`` is rendered from its view's camera in its view's look
(:data:`ports.textures.LOOKS`; one renderer per look), its expert action gets Gaussian noise of
its view's std (drawn from the step's key), and the state carries each env's camera pose at
every frame (``cam_pos``, ``cam_dir``: position and unit viewing direction in world
coordinates, as the renderer places the camera) and look (index into :data:`LOOK_NAMES`), which
:func:`view_record` adds to the shard.
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import mujoco
import numpy as np
from flax import struct

from ports.corpus_views import View, free_pose
from ports.metaworld_ref import make_reference_env, reference_expert_action, reference_policy
from ports.render import HostRenderer, RenderConfig
from ports.textures import LOOKS, apply_look

LOOK_NAMES = tuple(LOOKS)  # a shard's ``look`` indexes this (LOOKS only grows at its end)


@struct.dataclass
class ReferenceData:
    """The physics state of each env: qpos (B, nq), qvel (B, nv), mocap_pos (B, 1, 3), mocap_quat (B, 1, 4)."""

    qpos: np.ndarray
    qvel: np.ndarray
    mocap_pos: np.ndarray
    mocap_quat: np.ndarray


@struct.dataclass
class ReferenceState:
    """Host state of ``B`` reference envs: obs (B, 39), reward (B,), success (B,) bool, data, and the
    model fields the reset moved (body_pos (B, nbody, 3), site_pos (B, nsite, 3)) for rendering;
    with views, ``env`` (B,) each row's env index and its camera pose and look (module doc)."""

    obs: np.ndarray
    reward: np.ndarray
    success: np.ndarray
    data: ReferenceData
    body_pos: np.ndarray
    site_pos: np.ndarray
    env: np.ndarray | None = None
    cam_pos: np.ndarray | None = None
    cam_dir: np.ndarray | None = None
    look: np.ndarray | None = None


class ReferenceEnvs:
    """``reset(key, n) -> ReferenceState``, ``step(state, action (n, 4)) -> ReferenceState``,
    ``render(state, RenderConfig) -> uint8 (n, H, W, 3)``; ``max_path_length`` as metaworld's."""

    def __init__(self, task: str, action_repeat: int = 1):
        if action_repeat < 1:
            raise ValueError(f"action_repeat must be >= 1, got {action_repeat}")
        self.task, self.action_repeat = task, action_repeat
        self.envs: list = []
        self.renderers: dict[tuple[RenderConfig, str], HostRenderer] = {}
        self.views: list[View] | None = None
        self._scratch: list[mujoco.MjData] = []
        self.max_path_length = int(make_reference_env(task, randomize=False).max_path_length)

    def _grow(self, n: int) -> None:
        while len(self.envs) < n:
            env = make_reference_env(self.task, seed=len(self.envs), randomize=True)
            env.seeded_rand_vec = True
            self.envs.append(env)
            self._scratch.append(mujoco.MjData(env.model))

    def set_views(self, views: list[View] | None) -> None:
        """Env ``j`` of the following resets shows ``views[j]`` (None: every env as ``render`` says)."""
        self.views = None if views is None else list(views)

    def _camera_pose(self, j: int) -> tuple[np.ndarray, np.ndarray]:
        """Env ``j``'s camera (position, unit viewing direction) at its current state."""
        view = self.views[j]
        if not view.camera:
            return free_pose(view.lookat, view.distance, view.azimuth, view.elevation)
        env, d = self.envs[j], self._scratch[j]
        d.qpos[:], d.mocap_pos[:], d.mocap_quat[:] = env.data.qpos, env.data.mocap_pos, env.data.mocap_quat
        mujoco.mj_kinematics(env.model, d)
        mujoco.mj_comPos(env.model, d)
        mujoco.mj_camlight(env.model, d)
        cam = env.model.camera(view.camera).id
        return d.cam_xpos[cam].copy(), -d.cam_xmat[cam].reshape(3, 3)[:, 2]

    def _state(self, obs, reward, success) -> ReferenceState:
        envs = self.envs[: len(obs)]
        stack = lambda get: np.stack([get(e) for e in envs])
        data = ReferenceData(stack(lambda e: e.data.qpos.astype(np.float32)),
                             stack(lambda e: e.data.qvel.astype(np.float32)),
                             stack(lambda e: e.data.mocap_pos.astype(np.float32)),
                             stack(lambda e: e.data.mocap_quat.astype(np.float32)))
        views = {}
        if self.views is not None:
            poses = [self._camera_pose(j) for j in range(len(envs))]
            views = dict(env=np.arange(len(envs)), cam_pos=np.array([p for p, _ in poses], np.float32),
                         cam_dir=np.array([d for _, d in poses], np.float32),
                         look=np.array([LOOK_NAMES.index(v.look) for v in self.views[:len(envs)]], np.uint8))
        return ReferenceState(np.asarray(obs, np.float32), np.asarray(reward, np.float32),
                              np.asarray(success, bool), data,
                              stack(lambda e: e.model.body_pos.copy()), stack(lambda e: e.model.site_pos.copy()),
                              **views)

    def reset(self, key: jax.Array, n: int) -> ReferenceState:
        if self.views is not None and len(self.views) < n:
            raise ValueError(f"{len(self.views)} views set for {n} envs")
        self._grow(n)
        base = int(jax.random.randint(key, (), 0, 2**31 - 1 - n))
        obs = []
        for j, env in enumerate(self.envs[:n]):
            env.seed(base + j)
            obs.append(env.reset()[0])
        return self._state(obs, np.zeros(n), np.zeros(n, bool))

    def step(self, state: ReferenceState, action) -> ReferenceState:
        action = np.asarray(action, np.float64)
        obs, reward, success = [], [], []
        for env, a in zip(self.envs, action):
            total = 0.0
            for _ in range(self.action_repeat):
                o, r, _, _, info = env.step(a)
                total += r
            obs.append(o), reward.append(total), success.append(bool(info["success"]))
        return self._state(obs, reward, success)

    def policy(self, state: ReferenceState, key=None) -> np.ndarray:
        """(B, 4) scripted expert actions of every env; with views, plus each view's Gaussian noise
        (drawn from ``key``), clipped to [-1, 1]. Without views the scripts are deterministic."""
        action = np.stack([reference_expert_action(env, reference_policy_of(self.task), obs)
                           for env, obs in zip(self.envs, np.asarray(state.obs, np.float64))])
        if self.views is not None:
            scale = np.array([v.noise for v in self.views[:len(action)]])[:, None]
            noise = np.random.default_rng(np.asarray(jax.random.key_data(key))).standard_normal(action.shape)
            action = np.clip(action + scale * noise, -1.0, 1.0)
        return action.astype(np.float32)

    def _renderer(self, config: RenderConfig, look: str = "") -> HostRenderer:
        if (config, look) not in self.renderers:
            model = mujoco.MjModel.from_xml_path(self.envs[0].model_name)
            if look:
                apply_look(model, LOOKS[look])
            self.renderers[config, look] = HostRenderer(model, config)
        return self.renderers[config, look]

    def render(self, state: ReferenceState, config: RenderConfig = RenderConfig()) -> np.ndarray:
        if self.views is None:
            return self._renderer(config).render(state.data.qpos, state.data.mocap_pos, state.data.mocap_quat,
                                                 state.body_pos, state.site_pos)
        config = dataclasses.replace(config, camera="", camera_pos=None, flip_vertical=False, web_look=False)
        frames = []
        for i, j in enumerate(np.asarray(state.env)):
            view = self.views[j]
            renderer = self._renderer(config, view.look)
            if view.camera:
                camera = view.camera
            else:
                camera = mujoco.MjvCamera()
                camera.type = mujoco.mjtCamera.mjCAMERA_FREE
                camera.lookat[:], camera.distance = view.lookat, view.distance
                camera.azimuth, camera.elevation = view.azimuth, view.elevation
            frame = renderer.render_one(*(np.asarray(x[i], np.float64) for x in (
                state.data.qpos, state.data.mocap_pos, state.data.mocap_quat, state.body_pos, state.site_pos)),
                camera=camera)
            # cameras whose up vector points down (the corner ones) show the scene upside down: flip rows
            frames.append(frame[::-1].copy() if renderer.renderer.scene.camera[0].up[2] < 0 else frame)
        return np.stack(frames)

    def close(self) -> None:
        """Frees the renderers' GL contexts (explicitly: a context left to the garbage collector
        garbles the frames of the others) and the envs."""
        for r in self.renderers.values():
            r.renderer.close()
        self.renderers, self.envs = {}, []


def view_record(state) -> dict[str, np.ndarray]:
    """What a shard records per frame of envs with views: :func:`a2a_jax.data.format.mjx_state`'s
    arrays plus ``cam_pos``, ``cam_dir`` (float32 (B, 3)) and ``look`` (uint8 (B,), into LOOK_NAMES)."""
    from a2a_jax.data.format import mjx_state

    return {**mjx_state(state), "cam_pos": state.cam_pos, "cam_dir": state.cam_dir, "look": state.look}


_open: list[ReferenceEnvs] = []


def reference_envs(task: str, action_repeat: int = 1) -> ReferenceEnvs:
    """The :class:`ReferenceEnvs` of ``task``: reused while the same task is asked for again, else
    the previous one is closed (a renderer holds ~100 MB; a corpus visits 50 tasks in turn)."""
    if _open and (_open[0].task, _open[0].action_repeat) == (task, action_repeat):
        return _open[0]
    while _open:
        _open.pop().close()
    _open.append(ReferenceEnvs(task, action_repeat))
    return _open[0]


@functools.cache
def reference_policy_of(task: str):
    return reference_policy(task)
