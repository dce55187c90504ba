"""Small reset/reward helpers shared by several task modules (pure JAX, single env).

* :func:`rand_vec_until`: MetaWorld's rejection loops around ``_get_state_rand_vec``
  (``while bad(vec): vec = self._get_state_rand_vec()``), as a ``lax.while_loop``: the
  accepted draw has exactly the reference's distribution (uniform on the box, conditioned).
* :func:`touching_object`: ``SawyerXYZEnv.touching_object`` (both finger pads in contact with
  a geom, with positive normal force) from MJX contacts. MJX keeps fixed contact slots;
  inactive ones carry zero force, so summing ``efc_force`` at each slot's first row over the
  matching pairs is the reference's test. It reads the contacts of the last physics step,
  while the reference re-runs ``mj_forward`` after stepping: an approximation, used only for
  the ``grasp_success`` info key.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from a2a_jax.envs.metaworld.task import rand_vec


def rand_vec_until(sim, key, accept):
    """A draw of ``rand_vec`` with ``accept(vec)`` true (redrawn until it is)."""
    key, sub = jax.random.split(key)
    init = (key, rand_vec(sim, sub))

    def cond(carry):
        return ~accept(carry[1])

    def body(carry):
        key, sub = jax.random.split(carry[0])
        return key, rand_vec(sim, sub)

    return jax.lax.while_loop(cond, body, init)[1]


def touching_object(sim, data, geom: str) -> jax.Array:
    """True where both ``leftpad_geom`` and ``rightpad_geom`` push on ``geom``."""
    impl = getattr(data, "_impl", data)  # mjx >= 3.3 keeps contacts on the backend's data
    contact, efc_force = getattr(impl, "contact", None), getattr(impl, "efc_force", None)
    if contact is None or efc_force is None or contact.geom1.shape[0] == 0:
        return jnp.bool_(False)  # a backend without these fields: report no grasp
    obj = sim.geom(geom)
    force = efc_force[contact.efc_address]
    has_obj = (contact.geom1 == obj) | (contact.geom2 == obj)

    def pad_force(pad):
        g = sim.geom(pad)
        mask = has_obj & ((contact.geom1 == g) | (contact.geom2 == g))
        return jnp.sum(jnp.where(mask, force, 0.0))

    return (pad_force("leftpad_geom") > 0) & (pad_force("rightpad_geom") > 0)
