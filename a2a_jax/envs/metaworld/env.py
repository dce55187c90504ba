"""Batched MetaWorld v3 tasks, brax-style: ``reset(key, n_envs) -> State`` and
``step(State, action (B, 4)) -> State``, jitted and vmapped over envs, on one of two physics
backends (``PhysicsConfig.backend``): C MuJoCo on metaworld's own model (:mod:`host_sim`, the
default) or MJX on its MJX-ready conversion (:mod:`sim`).

Semantics follow ``metaworld.SawyerXYZEnv`` (goal hidden, as the paper): the action's xyz
moves the mocap by ``action_scale`` (clipped to the mocap box), its last entry drives the
fingers for ``frame_skip`` physics steps; the 39-dim observation is hand (3), gripper
opening (1), objects (14, padded), the previous frame's 18, and a zero goal (3); reward and
``success`` are the v3 reward functions; ``truncated`` at ``max_path_length``. A physics
blow-up sets ``State.nonfinite`` and freezes that env at its last finite state with reward 0
(metaworld's ``_did_see_sim_exception``).
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp

from a2a_jax.config import setting
from a2a_jax.envs.base import BackendConfig, Env, State, check_backend, finite, freeze
from a2a_jax.envs.metaworld.sim import Sim
from a2a_jax.envs.metaworld.task import INFO_KEYS, Task
from a2a_jax.envs.metaworld.tasks import get_task

OBS_DIM, ACTION_DIM, FRAME_DIM, OBJ_DIM = 39, 4, 18, 14


@dataclasses.dataclass(frozen=True)
class PhysicsConfig(BackendConfig):
    """The physics backend (``backend``, ``threads``: C MuJoCo on metaworld's own model, or MJX);
    the other fields are the MJX port's collision simplification and solver settings (see
    ports.metaworld_mjx), unused by ``mujoco``."""

    impl: str = setting("jax", choices=("jax", "warp"))  # "jax" or "warp" (MuJoCo Warp, GPU, where installed)
    solver_iterations: int = setting(10, min=1)  # constraint solver iterations per physics step
    ls_iterations: int = setting(10, min=1)  # line-search iterations per solver iteration
    max_geom_pairs: int = -1  # no broad-phase cap: see ports.metaworld_mjx.ConvertOptions
    max_contact_points: int = setting(32, min=1)  # contact points kept per geom pair
    max_mesh_vertices: int = setting(64, min=1)  # collision meshes are reduced to hulls of at most this many vertices
    cull_clearance: float = 0.01  # drop geom pairs never this close (m); < 0 keeps every pair


@dataclasses.dataclass(frozen=True)
class MetaWorldConfig:
    task: str = "drawer-open"
    physics: PhysicsConfig = PhysicsConfig()
    hand_reset_steps: int = 50  # metaworld's _reset_hand
    max_path_length: int | None = None  # None: metaworld's (500)


class MetaWorldEnv(Env):
    """One MetaWorld task, batched (:class:`a2a_jax.envs.base.Env`; ``State.edits`` holds the
    per-env :class:`ModelEdits`, ``State.info`` MetaWorld's info keys). Build with :func:`make_env`."""

    obs_dim, action_dim = OBS_DIM, ACTION_DIM

    def __init__(self, task: Task, sim: Sim, config: MetaWorldConfig):
        self.task, self.sim, self.config = task, sim, config
        self.max_path_length = config.max_path_length or int(sim.const["max_path_length"])
        super().__init__()

    @property
    def name(self) -> str:
        return self.task.name

    # ---- single env ----
    def _frame(self, data) -> jax.Array:
        """``_get_curr_obs_combined_no_goal``: (18,) hand, gripper opening, objects."""
        sim = self.sim
        hand = sim.body_xpos(data, "hand")
        fingers = sim.body_xpos(data, "rightclaw") - sim.body_xpos(data, "leftclaw")
        gripper = jnp.clip(jnp.linalg.norm(fingers) / 0.1, 0.0, 1.0)
        pos, quat = self.task.objects(sim, data)
        k = pos.shape[0] // 3
        objs = jnp.concatenate([jnp.concatenate([pos[3 * i:3 * i + 3], quat[4 * i:4 * i + 4]]) for i in range(k)])
        objs = jnp.zeros(OBJ_DIM, jnp.float32).at[: objs.shape[0]].set(objs.astype(jnp.float32))
        return jnp.concatenate([hand, gripper[None], objs]).astype(jnp.float32)

    def _clip_obs(self, obs):
        low = jnp.asarray(self.sim.const["hand_space_low"], jnp.float32)
        high = jnp.asarray(self.sim.const["hand_space_high"], jnp.float32)
        obs = obs.at[0:3].set(jnp.clip(obs[0:3], low, high)).at[18:21].set(jnp.clip(obs[18:21], low, high))
        return obs.at[3].set(jnp.clip(obs[3], -1, 1)).at[21].set(jnp.clip(obs[21], -1, 1))

    def _observe(self, data, prev_frame):
        frame = self._frame(data)
        return self._clip_obs(jnp.concatenate([frame, prev_frame, jnp.zeros(3, jnp.float32)]))

    def _pad_vars(self) -> dict:
        """``init_left_pad``/``init_right_pad``: pad positions of the model's initial pose."""
        data0 = self.sim.initial_data()
        return {"init_left_pad": self.sim.body_xpos(data0, "leftpad"),
                "init_right_pad": self.sim.body_xpos(data0, "rightpad")}

    def reset_one(self, key) -> State:
        sim = self.sim
        data, edits, task_vars = self.task.reset(sim, key)
        data = sim.kinematics(edits, data)
        task_vars = {**task_vars, **self._pad_vars()}
        frame = self._frame(data)
        obs = self._observe(data, frame)
        zeros = {k: jnp.float32(0) for k in INFO_KEYS}
        return State(data=data, edits=edits, task_vars=task_vars, obs=obs, reward=jnp.float32(0),
                     success=jnp.bool_(False), truncated=jnp.bool_(False), nonfinite=jnp.bool_(False),
                     steps=jnp.int32(0), info=zeros)

    def step_one(self, state: State, action) -> State:
        sim, data = self.sim, state.data
        data = sim.act(state.edits, data, jnp.clip(action[:3], -1.0, 1.0), action[3])
        nonfinite = state.nonfinite | ~finite(data)
        obs = self._observe(data, state.obs[:FRAME_DIM])
        reward, info = self.task.evaluate(sim, data, state.task_vars, obs, action)
        data, obs = freeze(nonfinite, (data, obs), (state.data, state.obs))
        info = {k: jnp.where(nonfinite, 0.0, v) for k, v in info.items()}
        steps = state.steps + 1
        return state.replace(data=data, obs=obs, reward=jnp.where(nonfinite, 0.0, reward).astype(jnp.float32),
                             success=(info["success"] > 0) & ~nonfinite,
                             truncated=steps >= self.max_path_length, nonfinite=nonfinite,
                             steps=steps, info=info)

    # ---- rendering (host, through ports) ----
    def render(self, state: State, config=None):
        """uint8 (B, H, W, 3) frames of ``state`` from ``config.camera`` (default: corner2
        moved as the official code, 128 px, upright)."""
        renderer = self._renderer(config or self.default_render_config())
        return renderer.render(state.data.qpos, state.data.mocap_pos, state.data.mocap_quat,
                               state.edits.body_pos, state.edits.site_pos)

    @functools.cache  # never evicted: freeing a renderer's GL context mid-process garbles the others' frames
    def _renderer(self, config):
        import mujoco

        from ports.render import HostRenderer

        return HostRenderer(mujoco.MjModel.from_xml_path(self.sim.const["xml"]), config)


@functools.cache
def _cached_env(config: MetaWorldConfig) -> MetaWorldEnv:
    from ports.metaworld_mjx import ConvertOptions, convert
    from ports.metaworld_ref import original_model, reset_workspace, task_constants

    task = get_task(config.task)
    const = task_constants(config.task, task.attrs)
    const["hand_reset_steps"] = config.hand_reset_steps
    p = config.physics
    if p.backend == "mujoco":
        from a2a_jax.envs.metaworld.host_sim import HostSim
        from ports.mujoco_host import HostPhysics

        model = original_model(config.task)
        pads = (model.geom("leftpad_geom").id, model.geom("rightpad_geom").id) if task.pad_contacts else None
        return MetaWorldEnv(task, HostSim.create(model, const, HostPhysics(model, p.threads, pads)), config)
    options = ConvertOptions(max_mesh_vertices=p.max_mesh_vertices, solver_iterations=p.solver_iterations,
                             ls_iterations=p.ls_iterations, max_geom_pairs=p.max_geom_pairs,
                             max_contact_points=p.max_contact_points, cull_clearance=p.cull_clearance)
    mj_model, _ = convert(const["xml"], options, reset_workspace(config.task))
    return MetaWorldEnv(task, Sim.create(mj_model, const, impl=p.impl), config)


def make_env(task: str | MetaWorldConfig, **overrides) -> MetaWorldEnv:
    """``make_env("door-open")`` or ``make_env(MetaWorldConfig(...))``; cached per config so
    compiled functions are shared by every caller in a process."""
    config = task if isinstance(task, MetaWorldConfig) else MetaWorldConfig(task=task, **overrides)
    get_task(config.task)  # unknown names fail here, listing the valid ones
    check_backend(config.physics.backend)
    return _cached_env(config)
