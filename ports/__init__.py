"""Adapters to foreign packages. ``a2a_jax`` reaches metaworld, dm_control, torch and
diffusers only through these modules; each imports its foreign package lazily."""
