"""Adapters to foreign packages. ``a2a_jax`` reaches metaworld, dm_control, torch and
diffusers only through these modules; each imports its foreign package lazily."""

import os as _os

# torch's OpenMP threads spin-wait between ops by default; on small CPU machines that makes the
# small ops of tiny models ~16x slower (measured on 2 cores: 6.2 ms vs 0.39 ms per conv). Passive
# waiting must be chosen before torch loads its OpenMP runtime, i.e. before any port imports it.
_os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
