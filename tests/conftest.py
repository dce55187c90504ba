import os
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import a2a_jax  # noqa: E402,F401  (sets XLA CPU flags before JAX starts)
import jax  # noqa: E402

# Share compiled MJX programs across test processes and CI steps.
jax.config.update("jax_compilation_cache_dir", os.environ.get("A2A_JAX_CACHE", os.path.expanduser("~/.cache/a2a_jax/xla")))
jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)
