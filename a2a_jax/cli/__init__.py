"""The ``a2a`` command line: ``a2a VERB [config=NAME_OR_PATH] [key=value ...]``.

Each verb loads its config dataclass from ``configs/<verb's yaml>.yaml`` (or ``config=...``)
with ``key=value`` overrides, then calls its entry in :mod:`a2a_jax.cli.verbs`, which calls one
library function. Verbs are imported lazily
so ``a2a tasks`` does not pay for JAX compilation or torch imports. A failure the user can fix
(:class:`a2a_jax.errors.UserError`) prints one line ``a2a VERB: <message>`` and exits 2;
``A2A_TRACEBACK=1`` shows the traceback as well.
"""

from __future__ import annotations

import contextlib
import dataclasses
import importlib
import os
import pathlib
import sys
import traceback
from typing import Callable

from a2a_jax import setup, share_accelerator_with_torch


@dataclasses.dataclass(frozen=True)
class Verb:
    entry: str  # its function in a2a_jax.cli.verbs: (config, overrides) -> exit code
    config: str  # "module:ConfigClass" ("" for none)
    default: str  # the config it loads without config=
    summary: str  # one line
    out: str = ""  # the config key of the folder it writes and locks ("": none, or a folder per run)


VERBS: dict[str, Verb] = {
    "tasks": Verb("tasks", "", "", "list every task with its prompts"),
    "demo": Verb("demo", "a2a_jax.envs.demo:DemoConfig", "demo",
                 "render a scripted-expert rollout to GIF/MP4, print success"),
    "collect": Verb("collect", "a2a_jax.data.collect:CollectConfig", "collect",
                    "collect / resume a demonstration dataset (frames, actions, states)", out="out"),
    "train-indomain": Verb("train_indomain", "a2a_jax.train.indomain:IndomainTrainConfig",
                           "indomain", "train / resume the in-domain latent video model", out="out_dir"),
    "train-prior": Verb("train_prior", "a2a_jax.train.prior:PriorTrainConfig", "train_prior",
                        "train / resume the stand-in prior on the corpus, export its folder", out="out_dir"),
    "train-idm": Verb("train_idm", "a2a_jax.planning.train_idm:IDMTrainConfig", "idm",
                      "train / resume the inverse dynamics model (frame pair -> action)", out="out_dir"),
    "finetune": Verb("finetune", "ports.adaptation_config:FinetuneConfig", "finetune",
                     "finetune / resume AnimateDiff's motion modules on in-domain clips", out="out_dir"),
    "dreambooth": Verb("dreambooth", "ports.adaptation_config:DreamBoothConfig",
                       "dreambooth", "train / resume a DreamBooth LoRA (SD UNet + text encoder) on stills", out="out_dir"),
    "eval-plan": Verb("eval_plan", "a2a_jax.eval.plan_success:EvalPlanConfig", "eval_plan",
                      "closed-loop visual planning success table: methods x tasks x seeds", out="out_dir"),
    "quickstart": Verb("quickstart", "a2a_jax.eval.miniature:MiniatureConfig", "quickstart",
                       "the paper's experiment in miniature: stand-in prior, seen + unseen tasks (CPU)", out="out_dir"),
    "supervise": Verb("supervise", "a2a_jax.rl.supervise:SuperviseConfig", "tdmpc_metaworld",
                      "train / resume / evaluate TD-MPC with ground-truth or Video-TADPoLe rewards"),
    "discriminate": Verb("discriminate", "a2a_jax.rewards.discriminate:DiscriminateConfig",
                         "discriminate", "offline TADPoLe grid: expert vs poor video margin per setting"),
    "fvd": Verb("fvd", "a2a_jax.eval.video_quality:FvdConfig", "fvd",
                "FVD of free-form generation / continued denoising, methods x seen/unseen tasks", out="out_dir"),
    "weights": Verb("weights", "a2a_jax.weights:WeightsConfig", "weights",
                    "per paper table: which checkpoints/<public repo> folders and files are present"),
}
# verbs whose torch models (AnimateDiff, VAE, I3D) share the accelerator with JAX
# (a2a_jax.share_accelerator_with_torch: JAX allocates on demand, up to its share)
SHARES_ACCELERATOR_WITH_TORCH = ("finetune", "dreambooth", "eval-plan", "supervise", "discriminate", "fvd")
HELP_FLAGS = ("-h", "--help", "help")
ERRORS_NOTE = "Errors you can fix print one line and exit 2; A2A_TRACEBACK=1 adds the Python traceback."


def usage() -> str:
    lines = ["usage: a2a VERB [config=NAME_OR_PATH] [key=value ...]", "       a2a VERB --help", "", "verbs:"]
    lines += [f"  {verb:<16} {v.summary}" for verb, v in VERBS.items()]
    return "\n".join(lines + ["", ERRORS_NOTE])


def _load(target: str):
    module, name = target.split(":")
    return getattr(importlib.import_module(module), name)


def out_folder(verb: str, overrides: list[str]) -> str | None:
    """The folder ``verb`` writes, from its argv without importing it: the ``out`` key's override,
    else its value in the config's YAML chain, else the config class's default (read from its
    module's source when it is defined there, else imported). None: the verb names no folder."""
    from a2a_jax.config import parse_overrides, read_yaml, split_cli_args

    v = VERBS[verb]
    if not v.out:
        return None
    name, rest = split_cli_args(v.default, overrides)
    for layer in (parse_overrides([a for a in rest if a.startswith(f"{v.out}=")]), read_yaml(name)):
        if v.out in layer:
            return str(layer[v.out])
    return str(class_default(v.config, v.out))


def class_default(target: str, field: str):
    """The default of ``field`` of the dataclass ``"module:Class"``: a literal in the module's source
    (no import), else the imported class's."""
    import ast
    import importlib.util

    module, name = target.split(":")
    tree = ast.parse(pathlib.Path(importlib.util.find_spec(module).origin).read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.ClassDef) and node.name == name:
            for item in node.body:
                if isinstance(item, ast.AnnAssign) and getattr(item.target, "id", None) == field and item.value:
                    with contextlib.suppress(ValueError):
                        return ast.literal_eval(item.value)
    return next(f.default for f in dataclasses.fields(_load(target)) if f.name == field)


def verb_help(verb: str) -> str:
    """What ``a2a VERB --help`` prints: the verb, its keys (default, type, meaning, limits) and the
    shipped configs it can start from."""
    from a2a_jax.config import describe, load_config, startable_configs

    v = VERBS[verb]
    if not v.config:
        return f"usage: a2a {verb}\n\n{v.summary} (takes no options).\n\n{ERRORS_NOTE}"
    cls = _load(v.config)
    lines = [f"usage: a2a {verb} [config=NAME_OR_PATH] [key=value ...]", "", f"{v.summary}.", "",
             f"config: {v.default} (default); also: {', '.join(startable_configs(cls, v.default)[1:]) or '-'}",
             "values are YAML (1e-4, [a, b], {k: v}); dotted keys reach nested sections", "",
             f"keys (type = value in config {v.default}):"]
    rows = describe(cls, defaults=load_config(cls, v.default))
    width = max(len(r.key) for r in rows)
    for r in rows:
        limits = f" [{r.limits}]" if r.limits else ""
        lines.append(f"  {r.key:<{width}}  {r.type} = {r.default}{limits}")
        lines.append(f"  {'':<{width}}    {r.meaning}")
    return "\n".join(lines + ["", ERRORS_NOTE])


def one_line(error: BaseException) -> str:
    """An error's message on one line (lines joined with '; ')."""
    parts = [part.strip() for part in str(error).splitlines() if part.strip()]
    return "; ".join(parts).replace(":;", ":") or type(error).__name__


SLOW_COMPILE_NOTE = "[a2a] still compiling (first run only: compiled programs are cached in {cache})\n"


def xla_alarm_filter(line: str) -> str:
    """One stderr line -> what to show: XLA's slow-compile alarm (its log header, its banner of
    asterisks and "Very slow compile? If you want to file a bug ...") reads like a failure; it
    becomes one note that compiling goes on. Every other line passes unchanged."""
    if "Very slow compile?" in line:
        return SLOW_COMPILE_NOTE.format(cache=os.environ.get("JAX_COMPILATION_CACHE_DIR", "the JAX cache"))
    if "slow_operation_alarm.cc" in line or (line.strip() and set(line.strip()) == {"*"}):
        return ""
    return line


def filter_stderr(keep: Callable[[str], str]) -> Callable[[], None]:
    """Routes file descriptor 2 (C++ logs included) through ``keep`` line by line; returns the
    function that restores it and waits until every line is written."""
    import threading

    sys.stderr.flush()
    real, saved, (read, write) = os.dup(2), os.dup(2), os.pipe()
    os.dup2(write, 2)
    os.close(write)

    def pump():
        with os.fdopen(read, "r", errors="replace") as src, os.fdopen(real, "w") as dst:
            for line in src:
                dst.write(keep(line))
                dst.flush()

    thread = threading.Thread(target=pump, daemon=True)
    thread.start()

    def restore():
        sys.stderr.flush()
        os.dup2(saved, 2)  # closes the pipe's write end: the pump reads to the end and stops
        os.close(saved)
        thread.join(timeout=5)

    return restore


def main(argv: list[str] | None = None) -> int:
    if argv is None:  # the console script: XLA's C++ logs go to fd 2
        restore = filter_stderr(xla_alarm_filter)
        try:
            return run(sys.argv[1:])
        finally:
            restore()
    return run(argv)


def run(argv: list[str]) -> int:
    setup()
    if not argv or argv[0] in HELP_FLAGS:
        print(usage())
        return 0
    verb, overrides = argv[0], argv[1:]
    if verb not in VERBS:
        import difflib

        match = difflib.get_close_matches(verb, list(VERBS), n=1)
        hint = f" (did you mean {match[0]!r}?)" if match else ""
        print(f"a2a: unknown verb {verb!r}{hint}; a2a --help lists them", file=sys.stderr)
        return 2
    from a2a_jax.errors import UserError

    try:
        if any(arg in HELP_FLAGS for arg in overrides):
            print(verb_help(verb))
            return 0
        # the folder's lock before the verb's imports (seconds), handed over to the verb's own
        from a2a_jax.run_folder import output_lock

        folder = out_folder(verb, overrides)
        with output_lock(folder, VERBS[verb].out, hand_over=True) if folder else contextlib.nullcontext():
            if verb in SHARES_ACCELERATOR_WITH_TORCH:
                share_accelerator_with_torch()
            result = call_verb(verb, overrides)
    except UserError as e:  # bad values, unknown names, missing / corrupt files, NaN, refused resume
        if os.environ.get("A2A_TRACEBACK"):
            traceback.print_exc()
        print(f"a2a {verb}: {one_line(e)}", file=sys.stderr)
        return 2
    except Exception as e:
        if not is_out_of_memory(e):
            raise
        if os.environ.get("A2A_TRACEBACK"):
            traceback.print_exc()
        print(f"a2a {verb}: out of memory ({one_line(e)[:160]}); lower batch_size / n_envs or start from a smaller "
              f"config (a2a {verb} --help lists them)", file=sys.stderr)
        return 2
    return int(result or 0)


def call_verb(verb: str, overrides: list[str]) -> int:
    """Loads ``verb``'s config (its default YAML, ``config=``, ``key=value`` overrides) and calls its
    entry in :mod:`a2a_jax.cli.verbs`."""
    from a2a_jax.cli import verbs
    from a2a_jax.config import ConfigError, load_cli_config

    v = VERBS[verb]
    if not v.config and overrides:
        raise ConfigError(f"`a2a {verb}` takes no options, got {overrides}")
    cfg = load_cli_config(_load(v.config), v.default, overrides) if v.config else None
    return int(getattr(verbs, v.entry)(cfg, overrides) or 0)


def is_out_of_memory(e: Exception) -> bool:
    """XLA's RESOURCE_EXHAUSTED (any device) or torch's OutOfMemoryError / MemoryError."""
    return isinstance(e, MemoryError) or type(e).__name__ == "OutOfMemoryError" or "RESOURCE_EXHAUSTED" in str(e)
