"""MetaWorld's reward-shaping utilities (``metaworld.utils.reward_utils`` and the base env's
``_gripper_caging_reward``) in JAX. Every function is elementwise and jit/vmap-able."""

from __future__ import annotations

import jax.numpy as jnp

_VALUE_AT_MARGIN = 0.1


def _sigmoid(x, value_at_1: float, kind: str):
    """Maps distance ``x >= 0`` (in margins) to (0, 1], 1 at 0 (dm_control's sigmoids)."""
    if kind == "gaussian":
        return jnp.exp(-0.5 * (x * jnp.sqrt(-2 * jnp.log(value_at_1))) ** 2)
    if kind == "long_tail":
        return 1 / ((x * jnp.sqrt(1 / value_at_1 - 1)) ** 2 + 1)
    if kind == "reciprocal":
        return 1 / (jnp.abs(x) * (1 / value_at_1 - 1) + 1)
    if kind == "hyperbolic":
        return 1 / jnp.cosh(x * jnp.arccosh(1 / value_at_1))
    if kind == "tanh_squared":
        return 1 - jnp.tanh(x * jnp.arctanh(jnp.sqrt(1 - value_at_1))) ** 2
    if kind == "linear":
        sx = x * (1 - value_at_1)
        return jnp.where(jnp.abs(sx) < 1, 1 - sx, 0.0)
    if kind == "quadratic":
        sx = x * jnp.sqrt(1 - value_at_1)
        return jnp.where(jnp.abs(sx) < 1, 1 - sx**2, 0.0)
    if kind == "cosine":
        sx = x * jnp.arccos(2 * value_at_1 - 1) / jnp.pi
        return jnp.where(jnp.abs(sx) < 1, (1 + jnp.cos(jnp.pi * sx)) / 2, 0.0)
    raise ValueError(f"unknown sigmoid {kind!r}")


def tolerance(x, bounds=(0.0, 0.0), margin=0.0, sigmoid="gaussian", value_at_margin=_VALUE_AT_MARGIN):
    """1 inside ``bounds``, decaying with distance/``margin`` outside (0 if ``margin == 0``).

    ``margin`` may be a traced array (MetaWorld computes margins from initial positions).
    """
    lower, upper = bounds
    x = jnp.asarray(x, jnp.float32)
    margin = jnp.asarray(margin, jnp.float32)
    in_bounds = (lower <= x) & (x <= upper)
    safe_margin = jnp.where(margin == 0, 1.0, margin)
    d = jnp.where(x < lower, lower - x, x - upper) / safe_margin
    outside = jnp.where(margin == 0, 0.0, _sigmoid(d, value_at_margin, sigmoid))
    return jnp.where(in_bounds, 1.0, outside)


def hamacher_product(a, b):
    """The Hamacher t-norm a*b / (a + b - a*b), 0 where both are 0."""
    denom = a + b - a * b
    return jnp.where(denom > 0, a * b / jnp.where(denom > 0, denom, 1.0), 0.0)


def gripper_caging_reward(sim, data, tv, action, obj_pos, obj_radius, pad_success_thresh,
                          object_reach_radius, xz_thresh, desired_gripper_effort=1.0,
                          high_density=False, medium_density=False):
    """``SawyerXYZEnv._gripper_caging_reward``: reward for caging/grasping ``obj_pos`` (3,).

    ``tv`` needs ``obj_init_pos`` and ``init_tcp`` (the env's values at reset).
    """
    if high_density and medium_density:
        raise ValueError("Can only be either high_density or medium_density")
    obj_init = tv["obj_init_pos"]
    pad_y = jnp.stack([sim.body_xpos(data, "leftpad")[1], sim.body_xpos(data, "rightpad")[1]])
    pad_to_obj = jnp.abs(pad_y - obj_pos[1])
    pad_to_obj_init = jnp.abs(pad_y - obj_init[1])
    caging_margin = jnp.abs(pad_to_obj_init - pad_success_thresh)
    caging_lr = tolerance(pad_to_obj, bounds=(obj_radius, pad_success_thresh),
                          margin=caging_margin, sigmoid="long_tail")
    caging_y = hamacher_product(caging_lr[0], caging_lr[1])

    tcp = sim.tcp_center(data)
    xz = jnp.array([0, 2])
    caging_xz_margin = jnp.linalg.norm(obj_init[xz] - tv["init_tcp"][xz]) - xz_thresh
    caging_xz = tolerance(jnp.linalg.norm(tcp[xz] - obj_pos[xz]), bounds=(0, xz_thresh),
                          margin=caging_xz_margin, sigmoid="long_tail")

    gripper_closed = jnp.minimum(jnp.maximum(0.0, action[-1]), desired_gripper_effort) / desired_gripper_effort
    caging = hamacher_product(caging_y, caging_xz)
    gripping = jnp.where(caging > 0.97, gripper_closed, 0.0)
    caging_and_gripping = hamacher_product(caging, gripping)
    if high_density:
        caging_and_gripping = (caging_and_gripping + caging) / 2
    if medium_density:
        tcp_to_obj = jnp.linalg.norm(obj_pos - tcp)
        tcp_to_obj_init = jnp.linalg.norm(obj_init - tv["init_tcp"])
        reach_margin = jnp.abs(tcp_to_obj_init - object_reach_radius)
        reach = tolerance(tcp_to_obj, bounds=(0, object_reach_radius), margin=reach_margin,
                          sigmoid="long_tail")
        caging_and_gripping = (caging_and_gripping + reach) / 2
    return caging_and_gripping
