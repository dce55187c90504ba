"""The ``a2a`` command line: one-line errors before any work, --help, value validation."""

from __future__ import annotations

import pytest

from a2a_jax import cli


def run(capsys, *argv: str) -> tuple[int, str, str]:
    rc = cli.main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


@pytest.mark.parametrize("argv, names", [
    (["demo", "task=door-opne"], ["task", "door-opne", "door-open"]),
    (["supervise", "tasks=[door-opne]"], ["tasks", "door-opne", "door-open"]),
    (["demo", "n_envs=-3"], ["n_envs", ">= 1", "-3"]),
    (["demo", "n_envs=0"], ["n_envs", ">= 1"]),
    (["supervise", "n_envs=0"], ["n_envs", ">= 1"]),
    (["train-indomain", "steps=-3"], ["steps", ">= 1", "-3"]),
    (["train-indomain", "batch_size=0"], ["batch_size", ">= 1"]),
    (["demo", "out=x.png"], ["out", ".gif", ".mp4", "x.png"]),
    (["demo", "--nope"], ["--nope", "key=value"]),
    (["demo", "config=nosuchconfig"], ["nosuchconfig", "known"]),
    (["demo", "rendr.height=3"], ["rendr", "did you mean 'render'"]),
])
def test_user_errors_are_one_line_exit_2_before_any_work(capsys, tmp_path, monkeypatch, argv, names):
    monkeypatch.chdir(tmp_path)  # any output folder a verb made would land here
    rc, out, err = run(capsys, *argv)
    assert rc == 2
    assert err.count("\n") == 1 and err.startswith(f"a2a {argv[0]}: "), err
    for name in names:
        assert name in err, (name, err)
    assert "Traceback" not in err
    assert list(tmp_path.iterdir()) == []  # nothing written


def test_traceback_on_request(capsys, monkeypatch):
    monkeypatch.setenv("A2A_TRACEBACK", "1")
    rc, _, err = run(capsys, "demo", "n_envs=0")
    assert rc == 2 and "Traceback" in err and err.strip().splitlines()[-1].startswith("a2a demo: ")


def test_unknown_verb(capsys):
    rc, _, err = run(capsys, "colect")
    assert rc == 2 and "'collect'" in err and err.count("\n") == 1


def test_missing_file_is_a_user_error(capsys, tmp_path):
    """A missing run folder our code names (MissingFileError) is one line, not a traceback."""
    from a2a_jax.checkpoints import load_run
    from a2a_jax.errors import MissingFileError, UserError
    from a2a_jax.planning.train_idm import IDM_RUN

    with pytest.raises(MissingFileError) as info:
        load_run(tmp_path / "nope", IDM_RUN)
    assert isinstance(info.value, UserError) and isinstance(info.value, FileNotFoundError)
    assert cli.one_line(MissingFileError("missing checkpoints:\n  a\n  b")) == "missing checkpoints: a; b"


def test_top_level_help_lists_every_verb(capsys):
    for flag in ("--help", "-h"):
        rc, out, _ = run(capsys, flag)
        assert rc == 0 and all(f"  {verb} " in out for verb in cli.VERBS) and "A2A_TRACEBACK" in out


def test_every_verb_has_one_entry_in_cli_verbs():
    """Each verb's entry is a function of a2a_jax.cli.verbs, and each function there is a verb's."""
    import inspect

    from a2a_jax.cli import verbs

    entries = {name for name, f in inspect.getmembers(verbs, inspect.isfunction) if f.__module__ == verbs.__name__}
    assert entries == {v.entry for v in cli.VERBS.values()}
    assert all(list(inspect.signature(getattr(verbs, e)).parameters) == ["cfg", "overrides"] for e in entries)


@pytest.mark.parametrize("verb", [v for v, spec in cli.VERBS.items() if spec.config])
def test_verb_help_gives_every_key_with_default_type_and_meaning(capsys, verb):
    from a2a_jax.config import describe, load_config

    rc, out, err = run(capsys, verb, "--help")
    assert rc == 0 and err == ""
    cls = cli._load(cli.VERBS[verb].config)
    rows = describe(cls, defaults=load_config(cls, cli.VERBS[verb].default))
    missing = [r.key for r in rows if not r.meaning]
    assert not missing, f"fields without a meaning (add a comment or setting(help=...)): {missing}"
    lines = out.splitlines()
    for r in rows:
        line = next(i for i, text in enumerate(lines) if text.startswith(f"  {r.key} "))
        assert f"{r.type} = {r.default}" in lines[line] and r.meaning in lines[line + 1]
    assert f"config: {cli.VERBS[verb].default} (default)" in out and "A2A_TRACEBACK=1" in out
    assert run(capsys, verb, "-h")[1] == out


def test_help_shows_limits_and_the_configs_to_start_from(capsys):
    _, out, _ = run(capsys, "train-indomain", "--help")
    assert "indomain_tiny" in out.split("config: indomain (default); also:")[1].splitlines()[0]
    assert any(line.startswith("  batch_size ") and "[>= 1]" in line for line in out.splitlines())
    _, out, _ = run(capsys, "demo", "--help")
    assert "ends in .gif | .mp4" in out
    rc, out, _ = run(capsys, "tasks", "--help")
    assert rc == 0 and "no options" in out


def _python(code: str, *args: str):
    import os
    import pathlib
    import subprocess
    import sys

    root = pathlib.Path(__file__).resolve().parents[1]
    env = {**os.environ, "PYTHONPATH": str(root), "OMP_WAIT_POLICY": "PASSIVE"}
    for name in ("TRANSFORMERS_VERBOSITY", "DIFFUSERS_VERBOSITY", "HF_HUB_DISABLE_PROGRESS_BARS"):
        env.pop(name, None)
    return subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, env=env, cwd=root,
                          timeout=300)


def test_python_dash_m_runs_the_command():
    proc = _python("import runpy, sys; sys.argv = ['a2a', 'tasks']; runpy.run_module('a2a_jax.cli', run_name='__main__')")
    assert proc.returncode == 0 and "DMC envs" in proc.stdout, proc.stderr[-1000:]


NOISE = ("Failed to import", "warp", "[transformers]", "torchvision", "kept in float32", "Loading weights",
         "Writing model shards", "Very slow compile")


def test_a2a_tasks_prints_no_dependency_noise():
    proc = _python("import sys; from a2a_jax.cli import main; sys.argv = ['a2a', 'tasks']; sys.exit(main())")
    assert proc.returncode == 0 and "drawer-open" in proc.stdout
    assert proc.stderr == "", proc.stderr
    assert not [word for word in NOISE if word in proc.stdout]


@pytest.mark.slow  # ~45 s on 2 cores (torch + diffusers import, tiny build)
def test_loading_a_tiny_animatediff_prints_no_library_warnings(tmp_path):
    pytest.importorskip("diffusers")
    proc = _python("import sys, a2a_jax, ports.animatediff as p; paths = p.build_tiny_animatediff(sys.argv[1]); "
                   "p.load_animatediff(p.AnimateDiffConfig(**paths, dtype='float32', num_frames=9, latent_size=8))",
                   str(tmp_path))
    assert proc.returncode == 0, proc.stderr
    assert not [word for word in NOISE if word in proc.stdout + proc.stderr], proc.stdout + proc.stderr


def test_xla_slow_compile_alarm_becomes_one_note():
    """XLA's C++ alarm goes to file descriptor 2: the console script filters it there; the other
    lines pass unchanged and in order."""
    code = ("import os, sys; from a2a_jax import cli\n"
            "def fake(argv):\n"
            "    os.write(2, b'E1218 09:00:00.1 7 slow_operation_alarm.cc:140] \\n' + b'*' * 32 + b'\\n'"
            " b'[Compiling module jit_step] Very slow compile? If you want to file a bug, run with envvar"
            " XLA_FLAGS=--xla_dump_to=/tmp/foo and attach the results.\\n' + b'*' * 32 + b'\\nW kept\\n')\n"
            "    print('python line', file=sys.stderr)\n"
            "    return 3\n"
            "cli.run = fake; sys.argv = ['a2a', 'tasks']; sys.exit(cli.main())")
    proc = _python(code)
    assert proc.returncode == 3
    assert proc.stderr.splitlines() == [cli.SLOW_COMPILE_NOTE.format(cache=proc.stderr.split(" in ")[1].split(")")[0])
                                         .strip(), "W kept", "python line"]


def huge_allocation(cfg, overrides):
    import jax.numpy as jnp

    return int(jnp.ones((1 << 42,), jnp.float32).sum())  # 16 TiB: XLA's RESOURCE_EXHAUSTED on any device


def test_out_of_memory_is_one_line_naming_what_to_lower(capsys, monkeypatch):
    from a2a_jax.cli import verbs

    monkeypatch.setattr(verbs, "huge", huge_allocation, raising=False)
    monkeypatch.setitem(cli.VERBS, "huge", cli.Verb("huge", "", "", "allocates 16 TiB"))
    rc, _, err = run(capsys, "huge")
    assert rc == 2 and err.count("\n") == 1 and err.startswith("a2a huge: out of memory (")
    assert "batch_size" in err and "Traceback" not in err


@pytest.mark.parametrize("verb", [verb for verb, v in cli.VERBS.items() if v.out])
def test_the_early_lock_takes_the_folder_the_verb_writes(verb):
    """The folder the CLI locks before importing the verb is the one the verb's config names."""
    from a2a_jax.config import load_cli_config

    v = cli.VERBS[verb]
    for argv in ([], [f"{v.out}=elsewhere/run"], ["config=indomain_tiny"] if verb == "train-indomain" else []):
        assert cli.out_folder(verb, argv) == getattr(load_cli_config(cli._load(v.config), v.default, argv), v.out)
