"""``dm_control.utils.rewards.tolerance`` and its sigmoids in JAX (same formulas, same checks).

``tolerance(x, bounds, margin, sigmoid, value_at_margin)`` is 1 inside ``bounds`` and falls
off outside with the chosen sigmoid, reaching ``value_at_margin`` at distance ``margin``.
Shapes follow ``x`` (any shape); the static arguments are Python floats/strings.
"""

from __future__ import annotations

import math

import jax.numpy as jnp

SIGMOIDS = ("gaussian", "hyperbolic", "long_tail", "reciprocal", "cosine", "linear", "quadratic", "tanh_squared")
DEFAULT_VALUE_AT_MARGIN = 0.1


def sigmoid(x, value_at_1: float, kind: str):
    """1 at ``x == 0``, ``value_at_1`` at ``|x| == 1``, in [0, 1] elsewhere."""
    if kind not in SIGMOIDS:
        raise ValueError(f"unknown sigmoid {kind!r}; known: {SIGMOIDS}")
    if kind in ("cosine", "linear", "quadratic"):
        if not 0 <= value_at_1 < 1:
            raise ValueError(f"value_at_1 must be in [0, 1) for {kind!r}, got {value_at_1}")
    elif not 0 < value_at_1 < 1:
        raise ValueError(f"value_at_1 must be in (0, 1) for {kind!r}, got {value_at_1}")
    if kind == "gaussian":
        return jnp.exp(-0.5 * (x * math.sqrt(-2 * math.log(value_at_1))) ** 2)
    if kind == "hyperbolic":
        return 1 / jnp.cosh(x * math.acosh(1 / value_at_1))
    if kind == "long_tail":
        return 1 / ((x * math.sqrt(1 / value_at_1 - 1)) ** 2 + 1)
    if kind == "reciprocal":
        return 1 / (jnp.abs(x) * (1 / value_at_1 - 1) + 1)
    if kind == "tanh_squared":
        return 1 - jnp.tanh(x * math.atanh(math.sqrt(1 - value_at_1))) ** 2
    scaled = x * {"cosine": math.acos(2 * value_at_1 - 1) / math.pi, "linear": 1 - value_at_1,
                  "quadratic": math.sqrt(1 - value_at_1)}[kind]
    inside = jnp.abs(scaled) < 1
    if kind == "cosine":
        return jnp.where(inside, (1 + jnp.cos(jnp.pi * scaled)) / 2, 0.0)
    if kind == "linear":
        return jnp.where(inside, 1 - scaled, 0.0)
    return jnp.where(inside, 1 - scaled ** 2, 0.0)


def tolerance(x, bounds: tuple[float, float] = (0.0, 0.0), margin: float = 0.0, sigmoid_kind: str = "gaussian",
              value_at_margin: float = DEFAULT_VALUE_AT_MARGIN):
    """dm_control's ``rewards.tolerance`` (``sigmoid_kind`` is its ``sigmoid`` argument)."""
    lower, upper = bounds
    if lower > upper:
        raise ValueError(f"lower bound {lower} > upper bound {upper}")
    if margin < 0:
        raise ValueError(f"margin must be non-negative, got {margin}")
    x = jnp.asarray(x)
    in_bounds = (lower <= x) & (x <= upper)
    if margin == 0:
        return jnp.where(in_bounds, 1.0, 0.0)
    distance = jnp.where(x < lower, lower - x, x - upper) / margin
    return jnp.where(in_bounds, 1.0, sigmoid(distance, value_at_margin, sigmoid_kind))
