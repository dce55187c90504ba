"""Observations and rewards of the DMC humanoid and dog tasks in JAX, as dm_control's
``suite.humanoid.Humanoid`` and ``suite.dog.Move`` compute them.

Every function reads a single env's physics through the attributes ``qpos, qvel, act, ctrl,
xpos (nbody, 3), xmat (nbody, 3, 3), sensordata`` (an ``mjx.Data``, or any object holding those
arrays, e.g. a reference simulator's data) and a :class:`Layout` of static ids taken from the
model the data belongs to (sensor addresses differ between the suite's and the converted
humanoid). Observations are flat float32 vectors in dm_control's key order (what TD-MPC's
wrapper concatenates); :data:`OBS_KEYS` names the pieces.
"""

from __future__ import annotations

import dataclasses
import math

import jax.numpy as jnp
import numpy as np

from a2a_jax.envs.dmc.rewards import tolerance

_HINGE = 3  # mjtJoint.mjJNT_HINGE

# humanoid (suite.humanoid)
STAND_HEIGHT = 1.4
HUMANOID_SPEEDS = {"stand": 0.0, "walk": 1.0, "run": 10.0}
# dog (suite.dog)
DOG_SPEEDS = {"walk": 1.0}
MIN_UPRIGHT_COSINE = math.cos(math.radians(30))
STAND_HEIGHT_FRACTION = 0.9

OBS_KEYS = {
    "humanoid": ("joint_angles", "head_height", "extremities", "torso_vertical", "com_velocity", "velocity"),
    "dog": ("joint_angles", "joint_velocites", "torso_pelvis_height", "z_projection", "torso_com_velocity",
            "inertial_sensors", "foot_forces", "touch_sensors", "actuator_state"),
}


@dataclasses.dataclass(frozen=True, eq=False)
class Layout:
    """Static indices into one model's data (numpy int arrays / Python ints)."""

    body: dict[str, int]
    sensor: dict[str, np.ndarray]  # name -> sensordata indices
    hinge_qpos: np.ndarray
    hinge_dof: np.ndarray

    @classmethod
    def of(cls, model) -> "Layout":
        """From a ``mujoco.MjModel`` (suite or converted)."""
        body = {model.body(b).name: b for b in range(model.nbody)}
        sensor = {model.sensor(s).name: np.arange(model.sensor_adr[s], model.sensor_adr[s] + model.sensor_dim[s])
                  for s in range(model.nsensor)}
        hinge = np.flatnonzero(model.jnt_type == _HINGE)
        return cls(body, sensor, np.asarray(model.jnt_qposadr[hinge]), np.asarray(model.jnt_dofadr[hinge]))

    def sensors(self, data, *names: str):
        return jnp.concatenate([data.sensordata[self.sensor[n]] for n in names])


# ---- humanoid ----
def humanoid_obs(layout: Layout, data) -> jnp.ndarray:
    """(67,): joint angles (21), head height (1), extremities in the torso frame (12),
    torso z-row (3), centre-of-mass velocity (3), qvel (27)."""
    torso = layout.body["torso"]
    frame, origin = data.xmat[torso], data.xpos[torso]
    extremities = [(data.xpos[layout.body[side + limb]] - origin) @ frame
                   for side in ("left_", "right_") for limb in ("hand", "foot")]
    parts = [data.qpos[7:], data.xpos[layout.body["head"], 2:3], *extremities, frame[2],
             layout.sensors(data, "torso_subtreelinvel"), data.qvel]
    return jnp.concatenate(parts).astype(jnp.float32)


def humanoid_reward(layout: Layout, data, move_speed: float) -> tuple[jnp.ndarray, dict]:
    """``Humanoid.get_reward``; returns (reward, its factors)."""
    standing = tolerance(data.xpos[layout.body["head"], 2], (STAND_HEIGHT, math.inf), STAND_HEIGHT / 4)
    upright = tolerance(data.xmat[layout.body["torso"], 2, 2], (0.9, math.inf), 1.9, "linear", 0.0)
    small_control = (4 + tolerance(data.ctrl, margin=1.0, sigmoid_kind="quadratic", value_at_margin=0.0).mean()) / 5
    com_velocity = layout.sensors(data, "torso_subtreelinvel")
    if move_speed == 0:
        move = tolerance(com_velocity[:2], margin=2.0).mean()
    else:
        speed = jnp.linalg.norm(com_velocity[:2])
        move = (5 * tolerance(speed, (move_speed, math.inf), move_speed, "linear", 0.0) + 1) / 6
    reward = small_control * standing * upright * move
    info = {"standing": standing, "upright": upright, "small_control": small_control, "move": move}
    return reward.astype(jnp.float32), {k: v.astype(jnp.float32) for k, v in info.items()}


# ---- dog ----
@dataclasses.dataclass(frozen=True)
class DogConstants:
    """Measured by ``Stand.initialize_episode`` on the default pose (the same every episode)."""

    stand_height: tuple[float, float]  # torso, pelvis heights x 0.9
    body_weight: float  # -gravity_z x subtree mass of the torso


def _z_projection(layout: Layout, data) -> jnp.ndarray:
    return jnp.stack([data.xmat[layout.body[b], 2] for b in ("skull", "torso", "pelvis")])  # (3, 3)


def _torso_pelvis_height(layout: Layout, data) -> jnp.ndarray:
    return jnp.stack([data.xpos[layout.body["torso"], 2], data.xpos[layout.body["pelvis"], 2]])


def _torso_com_velocity(layout: Layout, data) -> jnp.ndarray:
    return layout.sensors(data, "torso_linvel") @ data.xmat[layout.body["torso"]]


def dog_obs(layout: Layout, data) -> jnp.ndarray:
    """(223,): hinge angles (73) and velocities (73), torso/pelvis height (2), z projections (9),
    torso-frame com velocity (3), accelerometer/velocimeter/gyro (9), foot forces (12),
    touch (4), actuator activations (38)."""
    parts = [data.qpos[layout.hinge_qpos], data.qvel[layout.hinge_dof], _torso_pelvis_height(layout, data),
             _z_projection(layout, data).reshape(-1), _torso_com_velocity(layout, data),
             layout.sensors(data, "accelerometer", "velocimeter", "gyro"),
             layout.sensors(data, "foot_L", "foot_R", "hand_L", "hand_R"),
             layout.sensors(data, "palm_L", "palm_R", "sole_L", "sole_R"), data.act]
    return jnp.concatenate(parts).astype(jnp.float32)


def dog_reward(layout: Layout, data, move_speed: float, const: DogConstants) -> tuple[jnp.ndarray, dict]:
    """``Move.get_reward``: the product of torso, pelvis, 3 upright, touch and forward factors."""
    height = _torso_pelvis_height(layout, data)
    torso = tolerance(height[0], (const.stand_height[0], math.inf), const.stand_height[0])
    pelvis = tolerance(height[1], (const.stand_height[1], math.inf), const.stand_height[1])
    upright = tolerance(_z_projection(layout, data)[:, 2], (MIN_UPRIGHT_COSINE, math.inf), MIN_UPRIGHT_COSINE + 1,
                        "linear", 0.0)
    touch = tolerance(layout.sensors(data, "palm_L", "palm_R", "sole_L", "sole_R").sum(),
                      (const.body_weight, math.inf), const.body_weight, "linear", 0.9)
    forward = tolerance(_torso_com_velocity(layout, data)[0], (move_speed, 2 * move_speed), max(1.0, move_speed),
                        "linear", 0.0)
    forward = (4 * forward + 1) / 5
    reward = torso * pelvis * jnp.prod(upright) * touch * forward
    info = {"torso_height": torso, "pelvis_height": pelvis, "upright": jnp.prod(upright), "touch": touch,
            "forward": forward}
    return reward.astype(jnp.float32), {k: v.astype(jnp.float32) for k, v in info.items()}


def obs_layout(domain: str, model) -> dict[str, slice]:
    """Key -> slice of the flat observation (dm_control's dict, flattened in order)."""
    layout = Layout.of(model)
    sizes = {"humanoid": {"joint_angles": model.nq - 7, "head_height": 1, "extremities": 12, "torso_vertical": 3,
                          "com_velocity": 3, "velocity": model.nv},
             "dog": {"joint_angles": len(layout.hinge_qpos), "joint_velocites": len(layout.hinge_dof),
                     "torso_pelvis_height": 2, "z_projection": 9, "torso_com_velocity": 3, "inertial_sensors": 9,
                     "foot_forces": 12, "touch_sensors": 4, "actuator_state": model.na}}[domain]
    out, start = {}, 0
    for key in OBS_KEYS[domain]:
        out[key] = slice(start, start + sizes[key])
        start += sizes[key]
    return out
