"""A small MJX point-mass reaching task with the batched env API of the MetaWorld / DMC envs
(:class:`a2a_jax.envs.base.Env`; the target is ``State.task_vars["target"]``).

A unit mass slides on a plane (two slide joints, two motors, damping); each episode draws a
random start and a random target in ``[-0.25, 0.25]²``. Observation (6,): position, velocity,
target. Reward: ``1 - tanh(5·distance)`` (dense, in [0, 1]); ``success`` when the distance is
below 0.03. It exists so that TD-MPC's learning can be tested on CPU in seconds (the
MetaWorld arm compiles for minutes there); rendering is a cheap rasterised top view.
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

from a2a_jax.envs.base import Env, State, finite, freeze

ARENA = 0.25
SUCCESS_DISTANCE = 0.03

_XML = """
<mujoco model="pointmass">
  <option timestep="0.02" integrator="Euler"><flag contact="disable" gravity="disable"/></option>
  <worldbody>
    <body name="mass">
      <joint name="x" type="slide" axis="1 0 0" damping="2" range="-0.3 0.3" limited="true"/>
      <joint name="y" type="slide" axis="0 1 0" damping="2" range="-0.3 0.3" limited="true"/>
      <geom type="sphere" size="0.02" mass="1"/>
    </body>
  </worldbody>
  <actuator>
    <motor joint="x" gear="1" ctrlrange="-1 1" ctrllimited="true"/>
    <motor joint="y" gear="1" ctrlrange="-1 1" ctrllimited="true"/>
  </actuator>
</mujoco>
"""


@dataclasses.dataclass(frozen=True)
class PointMassConfig:
    max_path_length: int = 50
    frame_skip: int = 2


class PointMassEnv(Env):
    name = "pointmass"
    action_dim = 2
    obs_dim = 6

    def __init__(self, config: PointMassConfig = PointMassConfig()):
        self.config = config
        self.max_path_length = config.max_path_length
        self.mj_model = mujoco.MjModel.from_xml_string(_XML)
        self.model = mjx.put_model(self.mj_model)
        super().__init__()

    def _observe(self, data, target):
        return jnp.concatenate([data.qpos, data.qvel, target]).astype(jnp.float32)

    def _score(self, data, target):
        dist = jnp.linalg.norm(data.qpos - target)
        return (1.0 - jnp.tanh(5.0 * dist)).astype(jnp.float32), dist < SUCCESS_DISTANCE

    def reset_one(self, key) -> State:
        k_pos, k_target = jax.random.split(key)
        data = mjx.make_data(self.model)
        data = data.replace(qpos=jax.random.uniform(k_pos, (2,), minval=-ARENA, maxval=ARENA))
        data = mjx.forward(self.model, data)
        target = jax.random.uniform(k_target, (2,), minval=-ARENA, maxval=ARENA)
        return State(data=data, obs=self._observe(data, target), reward=jnp.float32(0), success=jnp.bool_(False),
                     truncated=jnp.bool_(False), nonfinite=jnp.bool_(False), steps=jnp.int32(0), info={},
                     task_vars={"target": target})

    def step_one(self, state: State, action) -> State:
        target = state.task_vars["target"]
        data = state.data.replace(ctrl=jnp.clip(action, -1.0, 1.0))
        data = jax.lax.fori_loop(0, self.config.frame_skip, lambda _, d: mjx.step(self.model, d), data)
        nonfinite = state.nonfinite | ~finite(data)
        data = freeze(nonfinite, data, state.data)
        reward, success = self._score(data, target)
        steps = state.steps + 1
        return state.replace(data=data, obs=self._observe(data, target), reward=jnp.where(nonfinite, 0.0, reward),
                             success=success & ~nonfinite, truncated=steps >= self.max_path_length,
                             nonfinite=nonfinite, steps=steps)

    def render(self, state: State, config=None, size: int = 32) -> np.ndarray:
        """uint8 (B, size, size, 3) top view: the mass red, the target green, on grey."""
        size = getattr(config, "height", size)
        pos, target = np.asarray(state.data.qpos), np.asarray(state.task_vars["target"])
        yy, xx = (np.mgrid[:size, :size] + 0.5) / size * 2 * ARENA * 1.2 - ARENA * 1.2
        frames = np.full((len(pos), size, size, 3), 96, np.uint8)
        radius2 = (0.05 * ARENA * 1.2 * 2) ** 2 * 4
        for i, (p, g) in enumerate(zip(pos, target)):
            frames[i][(xx - g[0]) ** 2 + (yy - g[1]) ** 2 < radius2] = (40, 200, 40)
            frames[i][(xx - p[0]) ** 2 + (yy - p[1]) ** 2 < radius2] = (220, 40, 40)
        return frames


@functools.cache
def make_env(config: PointMassConfig = PointMassConfig()) -> PointMassEnv:
    return PointMassEnv(config)
