"""Every ``bench/*.py`` script (found by glob, so new ones are covered) still starts: each answers
``--help`` (its imports and argument parser work), and the cheap ones run at their smallest size."""

from __future__ import annotations

import pathlib
import runpy
import sys

import pytest

BENCH = pathlib.Path(__file__).resolve().parent.parent / "bench"
SCRIPTS = sorted(p.name for p in BENCH.glob("*.py") if '__name__ == "__main__"' in p.read_text())
# the cheap ones at their smallest size: script -> arguments, a string its output must hold
TINY_RUNS = {
    "call_path.py": (["--sources", "ground_truth"], "back up a layer"),
    "dmc_divergence.py": (["--starts", "1", "--steps", "2"], "|"),
    "metaworld_divergence.py": (["--tasks", "reach", "--seeds", "1", "--steps", "2"], "|"),
}


def run_script(name: str, args: list[str], monkeypatch) -> int:
    monkeypatch.setattr(sys, "argv", [str(BENCH / name), *args])
    monkeypatch.syspath_prepend(str(BENCH))  # scripts import their neighbours (bench/timing.py)
    try:
        runpy.run_path(str(BENCH / name), run_name="__main__")
    except SystemExit as e:
        return 0 if e.code is None else e.code
    return 0


def test_the_glob_finds_the_scripts():
    assert {"prior_quality.py", "bench_miniature.py", "bench_planning.py"} <= set(SCRIPTS)
    assert "timing.py" not in SCRIPTS  # a helper module, no script
    assert set(TINY_RUNS) <= set(SCRIPTS)


@pytest.mark.parametrize("name", SCRIPTS)
def test_bench_script_answers_help(name, monkeypatch, capsys):
    assert run_script(name, ["--help"], monkeypatch) == 0
    assert "usage:" in capsys.readouterr().out


@pytest.mark.parametrize("name", sorted(TINY_RUNS))
def test_cheap_bench_script_runs_at_its_smallest_size(name, monkeypatch, capsys):
    args, expected = TINY_RUNS[name]
    assert run_script(name, args, monkeypatch) == 0
    assert expected in capsys.readouterr().out
