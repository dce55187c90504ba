"""How a tiny ``a2a supervise`` walks the layers while it builds a run (issue 28, "data that
climbs back up"): the path of control through the modules of ``a2a_jax/`` and ``ports/`` from
``supervise(cfg)`` to the start of the first training round (``train_round``), i.e. building
the grid, the run's mesh, env, reward source, TOLD model, fresh state, checkpoints and logs.
The rounds are left out: each repeats the same path, and what a run builds is what this measures.

The path (recorded with ``sys.setprofile``): the module control is in, changing at every
Python-level call into a function of another module and at every return back to the module of
the nearest ``a2a_jax`` / ``ports`` frame above (foreign frames in between, e.g. ``jax.jit``
tracing, are skipped; calls made while a module is imported are not counted). Calls within one
module collapse into one step. A *move* is one change of module; it goes *back up a layer*
when it leaves a lower layer for a higher one (tests/test_layers.py's ``LAYERS``; a ``ports/``
module, outside them, stands at the layer of the module that first called it): a return
from a call down, or a call up (a callback, or a method of an object a higher layer made:
printed apart). "Entered" counts the moves into a module.

Each source runs in a fresh process (no jit cache, no ``functools.cache`` of an earlier run):
``ground_truth`` (configs/tdmpc_tiny.yaml, the MJX point mass) and ``tadpole`` (the same on
MetaWorld door-open, Video-TADPoLe vanilla on a tiny random AnimateDiff built with
``ports.tiny_checkpoints``; needs torch + diffusers).

    python bench/call_path.py [--sources ground_truth tadpole] [--top 8] [--path]
"""

from __future__ import annotations

import argparse
import collections
import importlib.util
import json
import pathlib
import subprocess
import sys
import tempfile
from typing import Callable

import a2a_jax
from a2a_jax.tables import markdown_table

ROOT = pathlib.Path(a2a_jax.__file__).resolve().parent.parent  # the checkout this process imports
SOURCES = ("ground_truth", "tadpole")
STOP = ("a2a_jax.rl.supervise", "train_round")  # the first round starts: the setup path ends


def layer_map() -> tuple[dict[str, int], Callable[[str], str], list[str]]:
    """tests/test_layers.py's ``(part -> layer rank, module -> its part, layer names bottom first)``."""
    spec = importlib.util.spec_from_file_location("test_layers", ROOT / "tests" / "test_layers.py")
    layers = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(layers)
    return layers.RANK, layers.part_of, [name.replace(" | ", "/") for name, _ in layers.LAYERS]


def path_layers(path: list[tuple[str, str]], rank: dict[str, int], part_of: Callable[[str], str]) -> list[int]:
    """The layer rank of each step of ``path``; a ``ports`` module takes its first caller's."""
    ports: dict[str, int] = {}
    out: list[int] = []
    for module, _ in path:
        out.append(ports.setdefault(module, out[-1] if out else 0) if module.startswith("ports.")
                   else rank[part_of(module)])
    return out


def module_of(filename: str, cache: dict[str, str]) -> str:
    """``a2a_jax.rl.supervise`` for ``<ROOT>/a2a_jax/rl/supervise.py``; "" outside a2a_jax/ and ports/."""
    if filename not in cache:
        path = pathlib.Path(filename).resolve()
        parts = path.relative_to(ROOT).with_suffix("").parts if path.is_relative_to(ROOT) else ()
        inside = parts and parts[0] in ("a2a_jax", "ports") and path.suffix == ".py"
        cache[filename] = ".".join(parts[:-1] if parts[-1] == "__init__" else parts) if inside else ""
    return cache[filename]


class SetupDone(Exception):
    """Raised by the profiler when the first training round starts."""


def record_path(run: Callable[[], object]) -> list[tuple[str, str]]:
    """``run()`` under ``sys.setprofile`` until it calls :data:`STOP`: the path as
    ``(module, how it was entered: "call" | "return")`` steps, consecutive ones in one module collapsed."""
    names: dict[str, str] = {}
    path: list[tuple[str, str]] = []

    def profile(frame, event, arg):
        if event not in ("call", "return") or frame.f_code.co_name == "<module>":
            return
        here = module_of(frame.f_code.co_filename, names)
        if not here:
            return
        above, importing = frame.f_back, False
        caller = ""
        while above is not None:
            importing = importing or above.f_code.co_filename.startswith("<frozen importlib")
            caller = caller or module_of(above.f_code.co_filename, names)
            above = above.f_back
        if importing:
            return
        if event == "call" and (here, frame.f_code.co_name) == STOP:
            raise SetupDone
        to = here if event == "call" else caller
        if to and (not path or path[-1][0] != to):
            path.append((to, event))

    sys.setprofile(profile)
    try:
        run()
    except SetupDone:
        pass
    finally:
        sys.setprofile(None)
    return path


def tiny_overrides(source: str, tmp: str) -> list[str]:
    """configs/tdmpc_tiny.yaml's overrides of one source (tadpole: a tiny AnimateDiff written to ``tmp``)."""
    over = [f"out_dir={tmp}/runs", "gif_episodes=0"]
    if source == "ground_truth":
        return over
    from ports.tiny_checkpoints import build_tiny_animatediff

    paths = build_tiny_animatediff(pathlib.Path(tmp) / "ad")
    large = [f"reward.large.{k}={v}" for k, v in paths.items()] + [
        "reward.large.dtype=float32", "reward.large.device=cpu", "reward.large.latent_size=8"]
    return over + ["tasks=[door-open]", "reward.source=tadpole", "reward.tadpole.context_window=4",
                   "reward.tadpole.stride=2", *large]


def child(source: str, out: str) -> None:
    """This process's setup path of ``source``, written to ``out`` as JSON."""
    from a2a_jax.config import load_config
    from a2a_jax.rl.supervise import SuperviseConfig, supervise

    with tempfile.TemporaryDirectory() as tmp:
        cfg = load_config(SuperviseConfig, "tdmpc_tiny", tiny_overrides(source, tmp))
        path = record_path(lambda: supervise(cfg))
    pathlib.Path(out).write_text(json.dumps(path))


def traced(source: str) -> list[tuple[str, str]]:
    """The setup path of ``source``, recorded in a fresh process."""
    with tempfile.TemporaryDirectory() as tmp:
        out = pathlib.Path(tmp) / "path.json"
        proc = subprocess.run([sys.executable, __file__, "--child", source, str(out)], capture_output=True, text=True)
        if proc.returncode:
            raise RuntimeError(f"{source}: the traced run failed:\n{proc.stderr[-3000:]}")
        return [tuple(step) for step in json.loads(out.read_text())]


def path_counts(path: list[tuple[str, str]], layers: list[int]) -> dict:
    """Modules entered, moves, moves back up a layer (``layers``: each step's rank), the calls up
    among them ("a -> b"), and the moves into each module (a Counter)."""
    moves = list(zip(path, path[1:]))
    up = [(a, b) for (a, b), (la, lb) in zip(moves, zip(layers, layers[1:])) if lb > la]
    return {"modules": len({m for m, _ in path}), "moves": len(moves), "up": len(up),
            "calls_up": [f"{a[0]} -> {b[0]}" for a, b in up if b[1] == "call"],
            "entered": collections.Counter(b[0] for _, b in moves)}


def main() -> None:
    a2a_jax.setup()  # XLA flags, compile cache, MUJOCO_GL: before JAX's first computation
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sources", nargs="+", choices=SOURCES, default=list(SOURCES))
    parser.add_argument("--top", type=int, default=8, help="most-entered modules shown per source")
    parser.add_argument("--path", action="store_true", help="print each source's whole path too")
    parser.add_argument("--child", nargs=2, metavar=("SOURCE", "OUT"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        return child(*args.child)
    rank, part_of, names = layer_map()
    summary = [("reward source", "modules entered", "moves", "back up a layer", "of them calls up")]
    entered = [("reward source", "module", "layer", "entered")]
    for source in args.sources:
        path = traced(source)
        layers = path_layers(path, rank, part_of)
        c = path_counts(path, layers)
        short = [move.replace("a2a_jax.", "") for move in c["calls_up"]]
        summary.append((source, str(c["modules"]), str(c["moves"]), str(c["up"]), f"{len(short)}: " + ", ".join(short)))
        layer = {m: names[r] for (m, _), r in zip(path, layers)}  # a ports module: its first caller's
        entered += [(source, m, layer[m], str(n)) for m, n in c["entered"].most_common(args.top)]
        if args.path:
            print(f"{source}: " + " -> ".join(m.removeprefix("a2a_jax.") for m, _ in path) + "\n")
    print("setup path of a tiny `a2a supervise` (supervise() to the first train_round)")
    print(markdown_table(summary))
    print()
    print(markdown_table(entered))


if __name__ == "__main__":
    main()
