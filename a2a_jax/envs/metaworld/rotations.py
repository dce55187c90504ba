"""Rotation conversions that MetaWorld's observations go through, in JAX.

Several v3 tasks (coffee-push, soccer, reach, lever-pull, door-*) observe an object's
orientation as ``scipy.spatial.transform.Rotation.from_matrix(xmat).as_quat()``: scalar-last
``(x, y, z, w)``, *not* MuJoCo's ``(w, x, y, z)``, with the sign that scipy's algorithm picks
(no canonicalisation). :func:`scipy_quat_from_matrix` reproduces both.
"""

from __future__ import annotations

import jax.numpy as jnp


def scipy_quat_from_matrix(mat) -> jnp.ndarray:
    """``Rotation.from_matrix(mat.reshape(3, 3)).as_quat()`` for a rotation matrix (9,) or (3, 3).

    scipy's method (Markley's): pick the largest of the diagonal entries and the trace, build
    the quaternion from that case, normalise. The sign follows the case chosen, as in scipy.
    MuJoCo's ``xmat`` is orthonormal, so scipy's SVD re-orthogonalisation is a no-op here.
    """
    m = jnp.reshape(mat, (3, 3))
    trace = m[0, 0] + m[1, 1] + m[2, 2]
    choice = jnp.argmax(jnp.stack([m[0, 0], m[1, 1], m[2, 2], trace]))
    cases = jnp.stack([
        jnp.stack([1 - trace + 2 * m[0, 0], m[1, 0] + m[0, 1], m[2, 0] + m[0, 2], m[2, 1] - m[1, 2]]),
        jnp.stack([m[1, 0] + m[0, 1], 1 - trace + 2 * m[1, 1], m[2, 1] + m[1, 2], m[0, 2] - m[2, 0]]),
        jnp.stack([m[2, 0] + m[0, 2], m[2, 1] + m[1, 2], 1 - trace + 2 * m[2, 2], m[1, 0] - m[0, 1]]),
        jnp.stack([m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1], 1 + trace]),
    ])
    quat = cases[choice]
    return quat / jnp.linalg.norm(quat)
