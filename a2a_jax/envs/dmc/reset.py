"""Episode-start states of the DMC tasks, in JAX, per env (vmap outside).

Humanoid (``Humanoid.initialize_episode``): dm_control redraws every joint
(``randomize_limited_and_rotational_joints``: limited hinges uniform in range, the root
quaternion ``rand(4)`` normalised, root position kept) until the pose has no contact, a
sequential rejection loop that JAX cannot run per env. Here ``candidates`` poses are drawn at
once and the first contact-free one is taken. The first accepted draw of an i.i.d. sequence
has the same law whether the draws are made one by one or in a batch, so the result has
dm_control's distribution exactly unless all candidates penetrate (measured acceptance 74%
with dm_control: 0.26^16 ≈ 4e-10 at 16 candidates); then the least-penetrating one is
used. "No contact" is tested against the *suite's* full pair set (161 pairs, self contacts
included), not the converted model's, with exact capsule/sphere/plane distances.

Dog (``Stand.initialize_episode``): default pose, uniform heading, root velocities
``2·N(0,1)`` in x, y and yaw, activations uniform in the control range.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

_FREE, _HINGE = 0, 3
_PLANE, _SPHERE, _CAPSULE = 0, 2, 3


@dataclasses.dataclass(frozen=True, eq=False)
class JointSampler:
    """``randomize_limited_and_rotational_joints`` for models of free and hinge joints."""

    qpos0: np.ndarray
    hinge_adr: np.ndarray
    hinge_low: np.ndarray
    hinge_high: np.ndarray
    free_quat_adr: np.ndarray  # (n_free,) qpos address of each free joint's quaternion

    @classmethod
    def of(cls, model) -> "JointSampler":
        hinge, free, other = [], [], []
        for j in range(model.njnt):
            kind = int(model.jnt_type[j])
            if kind == _HINGE:
                hinge.append(j)
            elif kind == _FREE:
                free.append(j)
            else:
                other.append(model.joint(j).name)
        if other:
            raise NotImplementedError(f"joint sampler handles free and hinge joints; got others: {other}")
        hinge = np.asarray(hinge, int)
        limited = model.jnt_limited[hinge].astype(bool)
        low = np.where(limited, model.jnt_range[hinge, 0], -np.pi)
        high = np.where(limited, model.jnt_range[hinge, 1], np.pi)
        return cls(np.asarray(model.qpos0, np.float32), np.asarray(model.jnt_qposadr[hinge]), low.astype(np.float32),
                   high.astype(np.float32), np.asarray(model.jnt_qposadr[free]) + 3)

    def sample(self, key) -> jnp.ndarray:
        k_hinge, k_quat = jax.random.split(key)
        qpos = jnp.asarray(self.qpos0)
        angles = jax.random.uniform(k_hinge, self.hinge_low.shape, minval=self.hinge_low, maxval=self.hinge_high)
        qpos = qpos.at[self.hinge_adr].set(angles)
        for i, adr in enumerate(self.free_quat_adr):
            quat = jax.random.uniform(jax.random.fold_in(k_quat, i), (4,))
            qpos = qpos.at[adr:adr + 4].set(quat / jnp.linalg.norm(quat))
        return qpos


@dataclasses.dataclass(frozen=True, eq=False)
class PenetrationTest:
    """Signed distance of every candidate geom pair of a sphere/capsule/plane model."""

    pair_geoms: np.ndarray  # (P, 2) geom ids
    geom_type: np.ndarray
    radius: np.ndarray  # (ngeom,)
    half_length: np.ndarray  # (ngeom,) capsule half length, 0 for spheres

    @classmethod
    def of(cls, model, pairs) -> "PenetrationTest":
        types = set(int(t) for t in model.geom_type[np.unique(np.asarray(pairs))])
        if not types <= {_PLANE, _SPHERE, _CAPSULE}:
            raise NotImplementedError(f"penetration test handles plane/sphere/capsule geoms, model has types {types}")
        half = np.where(model.geom_type == _CAPSULE, model.geom_size[:, 1], 0.0)
        return cls(np.asarray(pairs, int), np.asarray(model.geom_type), model.geom_size[:, 0].astype(np.float32),
                   half.astype(np.float32))

    def min_distance(self, geom_xpos, geom_xmat) -> jnp.ndarray:
        """Smallest signed distance over the pairs (negative: penetration)."""
        axis = geom_xmat[:, :, 2]  # (ngeom, 3) local z in world
        half = jnp.asarray(self.half_length)[:, None]
        start, end = geom_xpos - half * axis, geom_xpos + half * axis
        g1, g2 = self.pair_geoms[:, 0], self.pair_geoms[:, 1]
        plane1 = self.geom_type[g1] == _PLANE
        if (self.geom_type[g2] == _PLANE).any():
            raise ValueError("pairs must list a plane first (MuJoCo orders pairs by geom type)")
        dist = jnp.where(
            plane1,
            _plane_distance(geom_xpos[g1], axis[g1], start[g2], end[g2]) - self.radius[g2],
            _segment_distance(start[g1], end[g1], start[g2], end[g2]) - self.radius[g1] - self.radius[g2])
        return dist.min()


def _plane_distance(origin, normal, a, b):
    """Distance of the lower endpoint of segment a-b above the plane (P,)."""
    return jnp.minimum(((a - origin) * normal).sum(-1), ((b - origin) * normal).sum(-1))


def _segment_distance(p1, q1, p2, q2):
    """Closest distance between segments p1-q1 and p2-q2 (batched (P, 3) -> (P,))."""
    d1, d2, r = q1 - p1, q2 - p2, p1 - p2
    a, e = (d1 * d1).sum(-1), (d2 * d2).sum(-1)
    b, c, f = (d1 * d2).sum(-1), (d1 * r).sum(-1), (d2 * r).sum(-1)
    tiny = 1e-12
    denom = a * e - b * b
    s = jnp.where(denom > tiny, jnp.clip((b * f - c * e) / jnp.maximum(denom, tiny), 0.0, 1.0), 0.0)
    s = jnp.where(e > tiny, s, jnp.clip(-c / jnp.maximum(a, tiny), 0.0, 1.0))  # second segment a point
    s = jnp.where(a > tiny, s, 0.0)  # first segment a point
    t = jnp.where(e > tiny, (b * s + f) / jnp.maximum(e, tiny), 0.0)
    # t outside [0, 1]: clamp it and recompute s for the clamped t
    t_clamped = jnp.clip(t, 0.0, 1.0)
    s = jnp.where((t != t_clamped) & (a > tiny), jnp.clip((b * t_clamped - c) / jnp.maximum(a, tiny), 0.0, 1.0), s)
    t = t_clamped
    return jnp.linalg.norm(p1 + d1 * s[:, None] - (p2 + d2 * t[:, None]), axis=-1)


def first_contact_free(qpos_candidates, min_distance) -> tuple[jnp.ndarray, jnp.ndarray]:
    """Picks the first candidate with ``min_distance >= 0`` (else the least penetrating);
    returns (qpos, accepted)."""
    free = min_distance >= 0
    index = jnp.where(free.any(), jnp.argmax(free), jnp.argmax(min_distance))
    return qpos_candidates[index], free.any()


def heading_quat(azimuth) -> jnp.ndarray:
    """Root quaternion of a yaw ``azimuth`` (w, x, y, z)."""
    return jnp.stack([jnp.cos(azimuth / 2), 0.0 * azimuth, 0.0 * azimuth, jnp.sin(azimuth / 2)])
