"""a2a-jax: Adapt2Act (ICLR 2025) in JAX.

The package reads like the paper: ``envs`` (MJX MetaWorld / DMC) -> ``data`` -> ``models``
-> ``composition`` -> ``planning`` | ``rewards`` -> ``rl`` -> ``eval``. Foreign packages
(metaworld, dm_control, torch/diffusers) are reached only through the sibling package ``ports``.
"""

__version__ = "0.1.0"

import os as _os

# Headless rendering: EGL (GPU, or Mesa on CPU) unless the user chose a backend.
_os.environ.setdefault("MUJOCO_GL", "egl")

# XLA's CPU fusion emitters (jaxlib 0.10) run MJX's kinematics ~200x slower on the Sawyer models
# (measured: 1.6 s vs 7.6 ms per call on a 2-core CPU); the classic emitters don't. jaxlib 0.11
# no longer knows the flag (and aborts on it), so it is set for older jaxlibs only, before JAX
# starts its backend.
def _jaxlib_minor() -> tuple[int, int]:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return tuple(int(part) for part in version("jaxlib").split(".")[:2])
    except (PackageNotFoundError, ValueError):
        return (0, 0)


if _jaxlib_minor() < (0, 11) and "xla_cpu_use_fusion_emitters" not in _os.environ.get("XLA_FLAGS", ""):
    _os.environ["XLA_FLAGS"] = (_os.environ.get("XLA_FLAGS", "") + " --xla_cpu_use_fusion_emitters=false").strip()

# Persist compiled XLA programs (MJX steps take minutes to compile on CPU) across processes.
_os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", _os.path.join(_os.path.expanduser("~"), ".cache", "a2a_jax", "xla"))
_os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "2")

JAX_SHARE_WITH_TORCH = "0.35"  # of the accelerator's memory, where torch models run beside JAX


def share_accelerator_with_torch() -> None:
    """Call before JAX's first use where torch models (AnimateDiff, VAE, I3D) share the accelerator:
    JAX allocates on demand instead of preallocating 75% of the memory, and grows to at most
    ``JAX_SHARE_WITH_TORCH`` of it (an explicit setting wins). Measured on an H100: uncapped, JAX's
    pool grew to ~61 GB while XLA autotuned the in-domain model's convolutions (programs with
    0.5 GB of temporaries), and AnimateDiff at 15 envs then ran out of memory."""
    _os.environ.setdefault("XLA_PYTHON_CLIENT_PREALLOCATE", "false")
    _os.environ.setdefault("XLA_PYTHON_CLIENT_MEM_FRACTION", JAX_SHARE_WITH_TORCH)

# Known-harmless noise of dependencies, silenced at its source (an explicit setting wins):
# transformers' torchvision-fallback notes, diffusers' "modules that should be kept in float32: []"
# and both libraries' weight-loading progress bars.
_os.environ.setdefault("TRANSFORMERS_VERBOSITY", "error")
_os.environ.setdefault("DIFFUSERS_VERBOSITY", "error")
_os.environ.setdefault("HF_HUB_DISABLE_PROGRESS_BARS", "1")


def _quiet_mjx_warp_import() -> None:
    """``mujoco.mjx.warp`` prints "Failed to import warp / mujoco_warp" on every import where the
    optional GPU backend (warp-lang) is not installed; drop exactly those lines."""
    import importlib.abc
    import importlib.machinery
    import re
    import sys

    noise = re.compile(r"Failed to import (warp|mujoco_warp): No module named '(warp|warp\.[\w.]+)'")

    class Loader(importlib.abc.Loader):
        def __init__(self, inner):
            self.inner = inner

        def create_module(self, spec):
            return self.inner.create_module(spec)

        def exec_module(self, module):
            import contextlib
            import io

            out = io.StringIO()
            try:
                with contextlib.redirect_stdout(out):
                    self.inner.exec_module(module)
            finally:
                kept = [line for line in out.getvalue().splitlines(True) if not noise.fullmatch(line.strip())]
                sys.stdout.write("".join(kept))

    class Finder(importlib.abc.MetaPathFinder):
        def find_spec(self, name, path, target=None):
            if name != "mujoco.mjx.warp":
                return None
            spec = importlib.machinery.PathFinder.find_spec(name, path, target)
            if spec is not None and spec.loader is not None:
                spec.loader = Loader(spec.loader)
            return spec

    sys.meta_path.insert(0, Finder())


_quiet_mjx_warp_import()
