import os
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import a2a_jax  # noqa: E402,F401  (sets MUJOCO_GL, XLA CPU flags and the compile cache before JAX starts)
