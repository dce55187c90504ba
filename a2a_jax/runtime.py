"""The process settings a2a-jax runs best with (:func:`setup`) and the accelerator's share where
torch models run beside JAX (:func:`share_accelerator_with_torch`). Nothing here runs on import."""

from __future__ import annotations

import os

# Persisted compiled XLA programs (MJX steps take minutes to compile on CPU), across processes.
COMPILE_CACHE = os.path.join(os.path.expanduser("~"), ".cache", "a2a_jax", "xla")
COMPILE_CACHE_MIN_SECONDS = 2


def setup() -> None:
    """The process settings a2a-jax runs best with; an explicit setting (an environment variable
    the user set) wins, and calling it again changes nothing. Call it before JAX's first
    computation (the XLA flags are read when JAX starts its backend).

    * ``MUJOCO_GL=egl``: headless rendering (EGL on a GPU, or Mesa on a CPU).
    * ``--xla_cpu_use_fusion_emitters=false`` on jaxlib < 0.11: its CPU fusion emitters run MJX's
      kinematics ~200x slower on the Sawyer models (1.6 s vs 7.6 ms a call on a 2-core CPU); 0.11
      no longer knows the flag (and aborts on it).
    * A persistent compile cache in ``~/.cache/a2a_jax/xla`` for programs that took >= 2 s.
    * Quiet dependencies: transformers' and diffusers' notes and weight-loading progress bars, and
      ``mujoco.mjx``'s "Failed to import warp" lines where the optional warp backend is absent.
    """
    os.environ.setdefault("MUJOCO_GL", "egl")
    if _jaxlib_minor() < (0, 11) and "xla_cpu_use_fusion_emitters" not in os.environ.get("XLA_FLAGS", ""):
        os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " --xla_cpu_use_fusion_emitters=false").strip()
    os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", COMPILE_CACHE)
    os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", str(COMPILE_CACHE_MIN_SECONDS))
    import sys

    if "jax" in sys.modules:  # JAX read its config from the environment when it was imported
        import jax

        jax.config.update("jax_compilation_cache_dir", os.environ["JAX_COMPILATION_CACHE_DIR"])
        jax.config.update("jax_persistent_cache_min_compile_time_secs",
                          float(os.environ["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"]))
    os.environ.setdefault("TRANSFORMERS_VERBOSITY", "error")
    os.environ.setdefault("DIFFUSERS_VERBOSITY", "error")
    os.environ.setdefault("HF_HUB_DISABLE_PROGRESS_BARS", "1")
    _quiet_mjx_warp_import()


def _jaxlib_minor() -> tuple[int, int]:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return tuple(int(part) for part in version("jaxlib").split(".")[:2])
    except (PackageNotFoundError, ValueError):
        return (0, 0)


def unet_train_compiler_options() -> dict[str, bool]:
    """XLA options for the video UNets' training step (``jax.jit(compiler_options=...)``): XLA's
    newer CPU fusion emitters, which :func:`setup` turns off process-wide on jaxlib < 0.11 for MJX.
    Measured on a 2-core CPU (one core, both compiled in one process): the miniature's in-domain
    step compiles in 37 s instead of 79 s and runs in 0.50 instead of 0.56 s, the stand-in prior's
    in 42 s instead of 58 s and 0.63 instead of 0.66 s; for the samplers the older emitters stay
    faster (docs/benchmarks.md, bench/cpu_programs.py). A GPU compile ignores the option; jaxlib >= 0.11: none."""
    return {"xla_cpu_use_fusion_emitters": True} if _jaxlib_minor() < (0, 11) else {}


JAX_SHARE_WITH_TORCH = "0.35"  # of the accelerator's memory, where torch models run beside JAX


def share_accelerator_with_torch() -> None:
    """Call before JAX's first use where torch models (AnimateDiff, VAE, I3D) share the accelerator:
    JAX allocates on demand instead of preallocating 75% of the memory, and grows to at most
    ``JAX_SHARE_WITH_TORCH`` of it (an explicit setting wins). Measured on an H100: uncapped, JAX's
    pool grew to ~61 GB while XLA autotuned the in-domain model's convolutions (programs with
    0.5 GB of temporaries), and AnimateDiff at 15 envs then ran out of memory."""
    os.environ.setdefault("XLA_PYTHON_CLIENT_PREALLOCATE", "false")
    os.environ.setdefault("XLA_PYTHON_CLIENT_MEM_FRACTION", JAX_SHARE_WITH_TORCH)


def _quiet_mjx_warp_import() -> None:
    """``mujoco.mjx.warp`` prints "Failed to import warp / mujoco_warp" on every import where the
    optional GPU backend (warp-lang) is not installed; drop exactly those lines (installed once)."""
    import importlib.abc
    import importlib.machinery
    import re
    import sys

    if any(type(f).__name__ == "QuietWarpFinder" for f in sys.meta_path):
        return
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

    class QuietWarpFinder(importlib.abc.MetaPathFinder):
        def find_spec(self, name, path, target=None):
            if name != "mujoco.mjx.warp":
                return None
            spec = importlib.machinery.PathFinder.find_spec(name, path, target)
            if spec is not None and spec.loader is not None:
                spec.loader = Loader(spec.loader)
            return spec

    sys.meta_path.insert(0, QuietWarpFinder())
