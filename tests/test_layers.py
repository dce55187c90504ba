"""The import rule of the layout (README "Layout"), read from the source with ``ast``: inside
``a2a_jax`` imports flow envs → data → models → composition → planning | rewards → rl → eval,
never upward, at module level or inside functions; planning and rewards never import each other;
``a2a_jax`` names no foreign package (torch, diffusers, metaworld, dm_control, ...) itself, and
importing any of its modules imports none of them (``ports/`` modules that do are imported only
inside functions)."""

from __future__ import annotations

import ast
import pathlib

ROOT = pathlib.Path(__file__).resolve().parents[1]

# the layer of each first-level part of a2a_jax, bottom first; a module may import its own layer and below
LAYERS = (
    ("shared", ("config", "errors", "parallel", "progress", "rng", "runtime", "run_folder", "checkpoints", "train_loop", "video",
                "tables", "pretrained", "weights", "grid")),
    ("envs", ("envs", "prompts")),  # prompts: the task table the env registry reads
    ("data", ("data",)),
    ("models", ("models", "diffusion")),
    ("composition", ("composition",)),
    ("planning | rewards", ("planning", "rewards", "train")),  # train/: the trainers beside them
    ("rl", ("rl",)),
    ("eval", ("eval",)),
    ("entry points", ("cli", "__init__")),
)
RANK = {part: rank for rank, (_, parts) in enumerate(LAYERS) for part in parts}
APART = {("planning", "rewards"), ("rewards", "planning")}

FOREIGN = ("torch", "diffusers", "transformers", "peft", "safetensors", "metaworld", "dm_control", "open_clip",
           "gymnasium")


def module_name(path: pathlib.Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports(name: str, source: str) -> list[tuple[str, bool]]:
    """``(imported module, at module level)`` for every import of module ``name``'s ``source``
    (relative imports resolved; ``from a2a_jax import x`` / ``from ports import x`` yield the module ``x``)."""
    package = name.split(".") if name.count(".") == 0 else name.split(".")[:-1]
    out: list[tuple[str, bool]] = []

    def visit(node: ast.AST, top: bool) -> None:
        for child in ast.iter_child_nodes(node):
            inner = top and not isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda))
            if isinstance(child, ast.Import):
                out.extend((a.name, top) for a in child.names)
            elif isinstance(child, ast.ImportFrom):
                base = child.module or ""
                if child.level:
                    base = ".".join(package[: len(package) - child.level + 1] + ([base] if base else []))
                if base in ("a2a_jax", "ports"):
                    out.extend((f"{base}.{a.name}", top) for a in child.names)
                else:
                    out.append((base, top))
            visit(child, inner)

    visit(ast.parse(source), True)
    return out


def part_of(module: str) -> str:
    return module.split(".")[1] if module.count(".") else "__init__"


def upward_imports(sources: dict[str, str]) -> list[str]:
    """``"importer -> imported (line kind)"`` for every import inside a2a_jax that breaks the layer order."""
    bad = []
    for name, source in sources.items():
        mine = part_of(name)
        for target, top in imports(name, source):
            if not target.startswith("a2a_jax."):
                continue
            theirs = part_of(target)
            if theirs not in RANK:
                continue  # "from a2a_jax import x" names are checked as a2a_jax.x
            if RANK[theirs] > RANK[mine] or (mine, theirs) in APART:
                where = "module level" if top else "in a function"
                bad.append(f"{name} ({LAYERS[RANK[mine]][0]}) -> {target} ({LAYERS[RANK[theirs]][0]}), {where}")
    return bad


def foreign_at_import(sources: dict[str, str]) -> dict[str, list[str]]:
    """Module -> the chain of module-level imports by which importing it imports a FOREIGN package."""
    graph = {name: [t for t, top in imports(name, src) if top] for name, src in sources.items()}
    chains: dict[str, list[str] | None] = {}

    def chain(name: str, seen: tuple[str, ...]) -> list[str] | None:
        if name in chains:
            return chains[name]
        found = None
        for target in graph.get(name, ()):
            if target.split(".")[0] in FOREIGN:
                found = [target]
            elif target in graph and target not in seen:
                rest = chain(target, (*seen, name))
                found = [target, *rest] if rest else None
            if found:
                break
        chains[name] = found
        return found

    return {name: c for name in graph if name.startswith("a2a_jax") and (c := chain(name, ()))}


def tree_sources() -> dict[str, str]:
    return {module_name(p): p.read_text() for part in ("a2a_jax", "ports") for p in (ROOT / part).rglob("*.py")}


def test_imports_inside_a2a_jax_never_go_upward():
    sources = {k: v for k, v in tree_sources().items() if k.startswith("a2a_jax")}
    assert {part_of(k) for k in sources} <= set(RANK), "a new part of a2a_jax needs its layer in LAYERS"
    assert upward_imports(sources) == []


def test_a2a_jax_imports_no_foreign_package_itself_or_on_import():
    sources = tree_sources()
    direct = [f"{name}: {target}" for name, src in sources.items() if name.startswith("a2a_jax")
              for target, _ in imports(name, src) if target.split(".")[0] in FOREIGN]
    assert direct == []
    assert foreign_at_import(sources) == {}


def test_the_rules_catch_what_they_forbid():
    """The checks on made-up modules: an upward import (module level or lazy), planning <-> rewards,
    and a torch import reached through a ports module imported at module level."""
    made_up = {
        "a2a_jax.data.collect": "import numpy\ndef f():\n    from a2a_jax.rl.agent import load_agent\n",
        "a2a_jax.envs.registry": "from a2a_jax.prompts import prompt_table\nfrom a2a_jax.eval import plan_success\n",
        "a2a_jax.rewards.source": "from ..planning import codec\nfrom a2a_jax.composition import compose\n",
        "a2a_jax.eval.plan_success": "from a2a_jax import pretrained\nfrom a2a_jax.rl import agent\n",
    }
    assert upward_imports(made_up) == [
        "a2a_jax.data.collect (data) -> a2a_jax.rl.agent (rl), in a function",
        "a2a_jax.envs.registry (envs) -> a2a_jax.eval (eval), module level",
        "a2a_jax.rewards.source (planning | rewards) -> a2a_jax.planning (planning | rewards), module level",
    ]
    ports = {"a2a_jax.eval.plan_success": "def f():\n    from ports.animatediff import load\nfrom ports.render import R\n",
             "ports.render": "import mujoco\nfrom ports.textures import t\n", "ports.textures": "import numpy\n",
             "a2a_jax.planning.codec": "from ports.animatediff import encode\n",
             "ports.animatediff": "import numpy\nimport torch\n"}
    assert foreign_at_import(ports) == {"a2a_jax.planning.codec": ["ports.animatediff", "torch"]}


def import_cycles(sources: dict[str, str]) -> list[list[str]]:
    """The cycles of the graph "module imports module" (at module level or in a function) among
    ``sources``: each strongly connected component of more than one module, sorted."""
    graph = {name: {t for t, _ in imports(name, src) if t in sources and t != name} for name, src in sources.items()}
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v: str) -> None:  # Tarjan
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                out.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return sorted(out)


def test_no_import_cycles():
    sources = {k: v for k, v in tree_sources().items() if not k.endswith("__init__") and k not in ("a2a_jax", "ports")}
    assert import_cycles(sources) == []
    assert import_cycles({"ports.a": "def f():\n    from ports.b import g\n", "ports.b": "from ports import a\n",
                          "ports.c": "import ports.a\n"}) == [["ports.a", "ports.b"]]


def test_importing_a2a_jax_changes_nothing_and_setup_does_the_settings():
    """``import a2a_jax`` leaves the environment and the import system as they were; ``setup()``
    sets the documented settings (an explicit one wins), once; the public names resolve."""
    import subprocess
    import sys

    code = ("import os, sys\n"
            "env, finders = dict(os.environ), list(sys.meta_path)\n"
            "import a2a_jax\n"
            "assert dict(os.environ) == env and sys.meta_path == finders, 'import a2a_jax changed the process'\n"
            "a2a_jax.setup(); a2a_jax.setup()\n"
            "assert os.environ['MUJOCO_GL'] == 'osmesa' and os.environ['JAX_COMPILATION_CACHE_DIR'] == a2a_jax.runtime.COMPILE_CACHE\n"
            "assert len(sys.meta_path) == len(finders) + 1\n"
            "missing = [n for n in a2a_jax.__all__ if not hasattr(a2a_jax, n)]\n"
            "assert not missing, missing\n"
            "print('ok')")
    env = {k: v for k, v in __import__("os").environ.items() if k not in ("JAX_COMPILATION_CACHE_DIR", "MUJOCO_GL")}
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300,
                          env={**env, "MUJOCO_GL": "osmesa"}, cwd=ROOT)
    assert proc.returncode == 0 and proc.stdout.strip() == "ok", proc.stderr[-2000:]
