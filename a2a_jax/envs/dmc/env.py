"""Batched DeepMind Control humanoid / dog tasks, with the env API of
:class:`a2a_jax.envs.base.Env`: ``reset(key, n_envs) -> State`` and ``step(State, action (B, nu))
-> State``, jitted, vmapped, on one of two physics backends (``DmcPhysicsConfig.backend``, see
:mod:`sim`): C MuJoCo on the suite's own model (the default) or MJX on its MJX-ready
conversion.

One env step = one dm_control control step = ``n_sub_steps`` physics steps (humanoid 5, dog 3, at
5 ms) with ``ctrl = action`` (unclipped, as dm_control; MuJoCo clamps inside); TD-MPC's action
repeat of 2 is :func:`a2a_jax.envs.wrappers.action_repeat`. After the physics steps, position- and
velocity-dependent quantities are recomputed at the new state (dm_control's legacy
``mj_step2``/``mj_step1`` stepping), acceleration-stage sensors (accelerometer, touch, force) keep
the values of the last physics step's forward pass, exactly as in dm_control. Reward and
observation are dm_control's (:mod:`tasks`). ``truncated`` after ``episode_length`` control steps
(dm_control: 1,000); DMC has no success signal (``success`` stays False). A physics blow-up sets
``nonfinite`` and freezes that env.
"""

from __future__ import annotations

import copy
import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np

from a2a_jax.envs.base import BackendConfig, Env, State, check_backend, finite, freeze
from a2a_jax.envs.dmc import check_task, tasks
from a2a_jax.envs.dmc import reset as reset_lib
from ports.dmc_mjx import ConvertOptions

# Video-TADPoLe / Adapt2Act render dm_control's camera 0 (a tracking camera) at these sizes.
RENDER_CAMERA = {"humanoid": "back", "dog": "y-axis"}
RENDER_SIZE = {"humanoid": 480, "dog": 512}


@dataclasses.dataclass(frozen=True)
class DmcPhysicsConfig(ConvertOptions, BackendConfig):
    """The physics backend (``backend``, ``threads``: C MuJoCo on the suite's own model, or MJX)
    and the MJX port's solver budget and contact caps (``ports.dmc_mjx.ConvertOptions``, unused
    by ``mujoco``)."""

    def convert_options(self) -> ConvertOptions:
        return ConvertOptions(**{f.name: getattr(self, f.name) for f in dataclasses.fields(ConvertOptions)})


@dataclasses.dataclass(frozen=True)
class DmcConfig:
    task: str = "dmc-humanoid-walk"
    physics: DmcPhysicsConfig = DmcPhysicsConfig()
    episode_length: int | None = None  # control steps; None: dm_control's (1,000)
    reset_candidates: int = 16  # humanoid: poses drawn at once for the contact-free rejection


class DmcEnv(Env):
    """One DMC task, batched (``State.info`` holds the reward factors, ``success`` stays
    False; ``sim`` is the backend's physics, ``mj_model`` its model). Build with :func:`make_env`."""

    def __init__(self, config: DmcConfig, sim, suite_model, episode_steps: int):
        self.config = config
        self.domain, self.task_kind = check_task(config.task)
        self.sim, self.suite_model = sim, suite_model
        self.mj_model = mj_model = sim.mj_model
        self.n_sub_steps = sim.n_sub_steps
        self.max_path_length = config.episode_length or episode_steps
        self.layout = tasks.Layout.of(mj_model)
        self.action_dim = int(mj_model.nu)
        self.obs_layout = tasks.obs_layout(self.domain, mj_model)
        self.obs_dim = max(s.stop for s in self.obs_layout.values())
        if self.domain == "humanoid":
            self.move_speed = tasks.HUMANOID_SPEEDS[self.task_kind]
            self.sampler = reset_lib.JointSampler.of(mj_model)
        else:
            self.move_speed = tasks.DOG_SPEEDS[self.task_kind]
            self.dog = self._dog_constants()
        super().__init__()

    @property
    def name(self) -> str:
        return self.config.task

    # ---- single env ----
    def _dog_constants(self) -> tasks.DogConstants:
        import mujoco

        data = mujoco.MjData(self.mj_model)  # default pose, as after dm_control's physics.reset()
        mujoco.mj_kinematics(self.mj_model, data)
        heights = data.xpos[[self.layout.body["torso"], self.layout.body["pelvis"]], 2]
        weight = -self.mj_model.opt.gravity[2] * self.mj_model.body_subtreemass[self.layout.body["torso"]]
        return tasks.DogConstants(tuple(float(h) * tasks.STAND_HEIGHT_FRACTION for h in heights), float(weight))

    def observe(self, data) -> jax.Array:
        return (tasks.humanoid_obs if self.domain == "humanoid" else tasks.dog_obs)(self.layout, data)

    def evaluate(self, data) -> tuple[jax.Array, dict]:
        if self.domain == "humanoid":
            return tasks.humanoid_reward(self.layout, data, self.move_speed)
        return tasks.dog_reward(self.layout, data, self.move_speed, self.dog)

    def initial_qpos_qvel_act(self, key):
        """A start state drawn as dm_control's ``initialize_episode`` does (see :mod:`reset`)."""
        mj = self.mj_model
        zeros_v, act = jnp.zeros(mj.nv, jnp.float32), jnp.zeros(mj.na, jnp.float32)
        if self.domain == "humanoid":
            keys = jax.random.split(key, self.config.reset_candidates)
            candidates = jax.vmap(self.sampler.sample)(keys)
            qpos, _ = reset_lib.first_contact_free(candidates, self.sim.clearance(candidates))
            return qpos, zeros_v, act
        k_yaw, k_vel, k_act = jax.random.split(key, 3)
        qpos = jnp.asarray(mj.qpos0, jnp.float32).at[3:7].set(
            reset_lib.heading_quat(jax.random.uniform(k_yaw, (), maxval=2 * jnp.pi)))
        qvel = zeros_v.at[jnp.array([0, 1, 5])].set(2 * jax.random.normal(k_vel, (3,)))
        low, high = mj.actuator_ctrlrange[:, 0], mj.actuator_ctrlrange[:, 1]
        act = jax.random.uniform(k_act, (mj.na,), minval=low, maxval=high)
        return qpos, qvel, act

    def state_from(self, qpos, qvel, act) -> State:
        """Env state at a given physics state (``mj_forward``, as after dm_control's reset)."""
        data = self.sim.start(qpos, qvel, act)
        _, info = self.evaluate(data)
        return State(data=data, obs=self.observe(data), reward=jnp.float32(0), success=jnp.bool_(False),
                     truncated=jnp.bool_(False), nonfinite=jnp.bool_(False), steps=jnp.int32(0),
                     info={k: jnp.float32(0) for k in info}, task_vars={})

    def reset_one(self, key) -> State:
        return self.state_from(*self.initial_qpos_qvel_act(key))

    def control_step(self, data, action):
        """One dm_control ``env.step``: (data, reward, reward factors)."""
        data = self.sim.step(data, action)
        reward, info = self.evaluate(data)
        return data, reward, info

    def step_one(self, state: State, action) -> State:
        data, reward, info = self.control_step(state.data, action)
        nonfinite = state.nonfinite | ~finite(data)
        data, obs = freeze(nonfinite, (data, self.observe(data)), (state.data, state.obs))
        info = {k: jnp.where(nonfinite, 0.0, v) for k, v in info.items()}
        steps = state.steps + 1
        return state.replace(data=data, obs=obs, reward=jnp.where(nonfinite, 0.0, reward).astype(jnp.float32),
                             truncated=steps >= self.max_path_length, nonfinite=nonfinite, steps=steps, info=info)

    # ---- rendering (host, through ports) ----
    def default_render_config(self):
        """Video-TADPoLe's view: dm_control camera 0 (tracking), 480 px (humanoid) / 512 px (dog), the
        natural look (procedural sky and grass, as its renders; ``natural_look=False``: the suite's own)."""
        from ports.render import RenderConfig

        size = RENDER_SIZE[self.domain]
        return RenderConfig(size, size, camera=RENDER_CAMERA[self.domain], camera_pos=None, flip_vertical=False,
                            natural_look=True)

    def render(self, state: State, config=None):
        """uint8 (B, H, W, 3) frames of ``state`` (default: :meth:`default_render_config`)."""
        return self.render_qpos(state.data.qpos, config)

    def render_qpos(self, qpos, config=None):
        qpos = np.asarray(qpos)
        renderer = self._renderer(config or self.default_render_config())
        empty = np.zeros((qpos.shape[0], 0, 3)), np.zeros((qpos.shape[0], 0, 4))
        return renderer.render(qpos, *empty)

    @functools.cache  # never evicted: freeing a renderer's GL context mid-process garbles the others' frames
    def _renderer(self, config):
        """A host renderer of the suite's own (visual) model; the MJX model shares its ids."""
        from ports.render import HostRenderer

        return HostRenderer(copy.deepcopy(self.suite_model), config)


@functools.cache
def _cached_env(config: DmcConfig) -> DmcEnv:
    from ports.dmc_mjx import converted, original_model, suite_timing

    domain, _ = check_task(config.task)
    suite, timing, p = original_model(domain), suite_timing(domain), config.physics
    if p.backend == "mujoco":
        from a2a_jax.envs.dmc.sim import HOST_DERIVED, HOST_VIEWS, HostSim
        from ports.mujoco_host import HostPhysics

        physics = HostPhysics(suite, p.threads, views=HOST_VIEWS, derived=HOST_DERIVED)
        return DmcEnv(config, HostSim(suite, timing.n_sub_steps, physics), suite, timing.episode_steps)
    from a2a_jax.envs.dmc.sim import MjxSim
    from ports.mjx_convert import candidate_pairs

    mj_model, _ = converted(domain, p.convert_options())
    penetration = reset_lib.PenetrationTest.of(suite, candidate_pairs(suite)) if domain == "humanoid" else None
    return DmcEnv(config, MjxSim.create(mj_model, timing.n_sub_steps, penetration), suite, timing.episode_steps)


def make_env(task: str | DmcConfig, **overrides) -> DmcEnv:
    """``make_env("dmc-dog-walk", episode_length=500)`` or ``make_env(DmcConfig(...))``; cached per
    config so compiled functions are shared by every caller in a process."""
    config = task if isinstance(task, DmcConfig) else DmcConfig(task=task, **overrides)
    check_task(config.task)
    check_backend(config.physics.backend)
    return _cached_env(config)


def random_policy(state: State, key) -> jax.Array:
    """Uniform actions in [-1, 1]^nu (the suite's action bounds), (B, nu)."""
    return jax.random.uniform(key, state.data.ctrl.shape, minval=-1.0, maxval=1.0)


def zero_policy(state: State, key) -> jax.Array:
    return jnp.zeros(state.data.ctrl.shape)


@functools.partial(jax.jit, static_argnums=(0, 1, 4))
def rollout(env: DmcEnv, policy, state: State, key, steps: int):
    """``steps`` env steps of ``policy(state, key) -> action (B, nu)`` (fresh key each step) as
    one ``lax.scan``; returns ``(final_state, {"qpos": (T, B, nq), "reward": (T, B)})``."""
    def body(s, k):
        s = env.step(s, policy(s, k))
        return s, (s.data.qpos, s.reward)

    final, (qpos, reward) = jax.lax.scan(body, state, jax.random.split(key, steps))
    return final, {"qpos": qpos, "reward": reward}
