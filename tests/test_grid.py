"""Grids over one local Ray of 2 CPUs (a2a_jax.grid): eval-plan's tiny grid and collect's shards
(and, slow, supervise's seeds) through two Ray workers equal the same grids in one process;
dependencies, one core per worker; a cell's user error stops the grid in one line naming it
(exit 2 from the CLI) with the finished cells kept; a worker SIGKILLed mid-cell is retried to a
byte-equal table; a killed driver's rerun resumes. The cluster cases: test_grid_cluster.py."""

from __future__ import annotations

import dataclasses
import json
import os
import pathlib
import re
import signal
import subprocess
import sys
import threading
import time

import pytest

from a2a_jax.errors import UserError
from a2a_jax.grid import SINGLE_THREAD_FLAGS, Cell, GridConfig, run_grid

ray = pytest.importorskip("ray")
ROOT = pathlib.Path(__file__).resolve().parents[1]


# ------------------------------------------------------------------ fake cells (run in Ray workers)


def where(x, log, sleep=0.0):
    """``x * x`` and where it ran (after ``sleep`` seconds)."""
    time.sleep(sleep)
    log(f"cell {x}")
    return {"value": x * x, "pid": os.getpid(), "node": ray.get_runtime_context().get_node_id(),
            "cores": sorted(os.sched_getaffinity(0)), "xla_flags": os.environ.get("XLA_FLAGS", "")}


def die_once(x, marker, log):
    """Killed (SIGKILL, by itself: as by the OOM killer) the first time it runs, ``x * x`` after."""
    path = pathlib.Path(marker)
    if not path.exists():
        path.write_text(str(os.getpid()))
        os.kill(os.getpid(), signal.SIGKILL)
    return {"value": x * x}


def refuse(log):
    raise UserError("bad value x=3; set x=2")


def crash(log):
    raise ZeroDivisionError("boom")


def table_run(cells, cfg, out: pathlib.Path):
    """A grid writing its table as the callers do: the driver appends each cell's row, sorted, atomically."""
    rows = {}

    def on_done(cell, result):
        rows[cell.name] = result["value"]
        tmp = out.with_suffix(".tmp")
        tmp.write_text("".join(json.dumps([k, rows[k]]) + "\n" for k in sorted(rows)))
        tmp.replace(out)

    run_grid(cells, cfg, on_done, log=lambda s: None)
    return out.read_bytes()


def driver(out: str, n: int, sleep: float) -> None:
    """A separate driver: a grid of ``n`` cells resuming from ``out`` (its keys are not run again)."""
    path = pathlib.Path(out)
    rows = dict(json.loads(line) for line in path.read_text().splitlines()) if path.exists() else {}
    cells = [Cell(("sq", i), slow_square, (i, sleep)) for i in range(n) if f"sq {i}" not in rows]

    def on_done(cell, result):
        rows[cell.name] = result
        tmp = path.with_suffix(".tmp")
        tmp.write_text("".join(json.dumps([k, rows[k]]) + "\n" for k in sorted(rows)))
        tmp.replace(path)

    run_grid(cells, GridConfig(workers=2), on_done, log=print)


def slow_square(x, sleep, log):
    time.sleep(sleep)
    return x * x


# --------------------------------------------------------- one local Ray (local_ray: tests/conftest.py)


def test_cells_run_after_their_dependencies_once_each_pinned_to_one_core(local_ray):
    done = []
    cells = [Cell(("c",), where, (3,), after=(("a",), ("b",))), Cell(("a",), where, (1,), group="g"),
             Cell(("b",), where, (2,), after=(("gone",),), group="g")]  # ("gone",): not in the grid, counts as done
    run_grid(cells, GridConfig(workers=2), lambda c, r: done.append((c.key, r)), log=lambda s: None)
    assert [k for k, _ in done][-1] == ("c",) and sorted(k for k, _ in done) == [("a",), ("b",), ("c",)]
    assert {k[0]: r["value"] for k, r in done} == {"a": 1, "b": 4, "c": 9}
    assert os.getpid() not in {r["pid"] for _, r in done}
    assert all(len(r["cores"]) == 1 and SINGLE_THREAD_FLAGS in r["xla_flags"] for _, r in done)  # 2 cores, 2 workers
    with pytest.raises(ValueError, match="wait on each other"):
        run_grid([Cell(("a",), where, (1,), after=(("b",),)), Cell(("b",), where, (2,), after=(("a",),))],
                 GridConfig(workers=2), lambda c, r: None)
    with pytest.raises(ValueError, match="unique"):
        run_grid([Cell(("a",), where, (1,)), Cell(("a",), where, (2,))], GridConfig(workers=2), lambda c, r: None)


def test_a_cells_user_error_stops_the_grid_in_one_line_keeping_finished_cells(local_ray, tmp_path):
    done, lines = [], []
    cells = [Cell(("ok",), where, (2,)), Cell(("bad",), refuse, after=(("ok",),)), Cell(("never",), where, (3,),
                                                                                    after=(("bad",),))]
    with pytest.raises(UserError, match=r"^bad value x=3; set x=2 \(in cell 'bad'\)$"):
        run_grid(cells, GridConfig(workers=2), lambda c, r: done.append(c.key), log=lines.append)
    assert done == [("ok",)]
    with pytest.raises(RuntimeError, match=r"(?s)1 cell\(s\) failed: \['z'\] \(and 1 waiting on them not run\)"
                                           r".*ZeroDivisionError: boom"):
        run_grid([Cell(("z",), crash), Cell(("fine",), where, (1,)), Cell(("after z",), where, (2,), after=(("z",),))],
                 GridConfig(workers=2), lambda c, r: done.append(c.key), log=lines.append)
    assert ("fine",) in done and "[grid] cell 'z' failed: ZeroDivisionError: boom" in lines


def test_a_worker_killed_mid_cell_is_retried_to_the_same_table(local_ray, tmp_path):
    cells = [Cell(("sq", i), die_once, (i, str(tmp_path / f"died{i}"))) for i in range(4)]
    clean = [Cell(("sq", i), where, (i,)) for i in range(4)]
    retried = table_run(cells[:1] + clean[1:], GridConfig(workers=2), tmp_path / "retried.jsonl")
    assert (tmp_path / "died0").exists()  # its first worker died by SIGKILL
    assert retried == table_run(clean, GridConfig(workers=2), tmp_path / "clean.jsonl")
    with pytest.raises(RuntimeError, match=r"\['sq 1'\]"):  # no retries left: the cell is named
        table_run([cells[1]], GridConfig(workers=2, max_retries=0), tmp_path / "none.jsonl")


def test_a_worker_killed_by_its_pid_mid_cell_is_retried(local_ray, tmp_path):
    marker = tmp_path / "pid"
    cells = [Cell(("slow",), _slow_marked, (5, str(marker)))] + [Cell(("sq", i), where, (i,)) for i in range(3)]

    def kill_when_started():
        while not marker.exists() or not marker.read_text():
            time.sleep(0.05)
        os.kill(int(marker.read_text()), signal.SIGKILL)

    killer = threading.Thread(target=kill_when_started)
    killer.start()
    got = table_run(cells, GridConfig(workers=2), tmp_path / "t.jsonl")
    killer.join()
    assert got == b'["slow", 25]\n["sq 0", 0]\n["sq 1", 1]\n["sq 2", 4]\n'


def _slow_marked(x, marker, log):
    """Writes its pid to ``marker`` and sleeps, the first time; returns at once once the marker holds a pid."""
    path = pathlib.Path(marker)
    if path.exists():
        return {"value": x * x}
    path.write_text(str(os.getpid()))
    time.sleep(60)
    return {"value": -1}


def test_a_killed_driver_resumes_the_finished_cells(local_ray, tmp_path):
    out = tmp_path / "table.jsonl"
    env = {**os.environ, "PYTHONPATH": f"{ROOT}{os.pathsep}{ROOT / 'tests'}", "RAY_USAGE_STATS_ENABLED": "0"}
    code = f"import test_grid as t; t.driver({str(out)!r}, 6, {{s}})"
    proc = subprocess.Popen([sys.executable, "-c", code.format(s=1.0)], env=env, cwd=ROOT,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    deadline = time.time() + 240
    while time.time() < deadline and (not out.exists() or len(out.read_text().splitlines()) < 2):
        time.sleep(0.2)
    os.killpg(proc.pid, signal.SIGKILL)  # the driver and the Ray it started
    proc.wait()
    before = out.read_text().splitlines()
    assert 2 <= len(before) < 6
    res = subprocess.run([sys.executable, "-c", code.format(s=0.0)], env=env, cwd=ROOT, capture_output=True, text=True,
                         timeout=240)
    assert res.returncode == 0, res.stderr[-2000:]
    assert out.read_text() == "".join(json.dumps([f"sq {i}", i * i]) + "\n" for i in sorted(range(6), key=lambda i: f"sq {i}"))
    assert f"{6 - len(before)} cells on" in res.stdout  # only the rest ran


# -------------------------------------------------------------------- eval-plan through Ray


def tiny_eval_plan(root: pathlib.Path):
    """eval-plan at a tiny size: the oracle and an untrained in-domain model (2 DDIM steps) on one
    task, 2 rollouts of 2 agent steps each at 32 px, an untrained IDM: 2 (method, task) cells."""
    from a2a_jax.config import load_config
    from a2a_jax.diffusion.sampling import SamplerConfig
    from a2a_jax.eval.miniature import untrained_run
    from a2a_jax.eval.plan_success import EvalPlanConfig, PlanMethod
    from a2a_jax.planning.train_idm import IDMTrainConfig, untrained_idm
    from a2a_jax.train.indomain import IndomainTrainConfig
    from ports.render import RenderConfig

    idm = untrained_idm(load_config(IDMTrainConfig, "idm_tiny", ["model.conv.image_size=32", f"out_dir={root / 'idm'}"]))
    small = untrained_run(load_config(IndomainTrainConfig, "indomain_tiny", ["model.latent_size=4"]), root / "indomain")
    return EvalPlanConfig(methods=(PlanMethod("oracle", "oracle"), PlanMethod("small", "indomain", indomain=str(small))),
                          tasks=("reach",), seeds=(0,), rollouts=2, max_steps=2, action_repeat=1,
                          actions_per_plan=1, idm=str(idm), codec="standin", sampler=SamplerConfig(num_steps=2, guidance=None),
                          render=RenderConfig(height=32, width=32, fast=True), out_dir=str(root / "eval"))


def test_eval_plan_through_two_ray_workers_equals_one_process(local_ray, tmp_path):
    from a2a_jax.eval.plan_success import evaluate

    cfg = tiny_eval_plan(tmp_path)
    here = evaluate(dataclasses.replace(cfg, out_dir=str(tmp_path / "here")), log=lambda s: None)
    lines = []
    ray_cfg = dataclasses.replace(cfg, out_dir=str(tmp_path / "ray"), ray=GridConfig(workers=2))
    there = evaluate(ray_cfg, log=lines.append)
    assert there == here
    assert (tmp_path / "ray" / "results.jsonl").read_bytes() == (tmp_path / "here" / "results.jsonl").read_bytes()
    assert "[eval-plan] 2 cells on 2 Ray worker(s) (local, 2 CPUs) (0/2 cells done)" in lines
    assert all((tmp_path / "ray" / "gifs" / m / f"{t}.gif").is_file() for m in ("oracle", "small") for t in cfg.tasks)
    lines.clear()  # a rerun with resume keeps every cell
    again = evaluate(dataclasses.replace(ray_cfg, resume=True), log=lines.append)
    assert again == here and not any("Ray worker" in line for line in lines)


def test_a_user_error_in_an_eval_plan_cell_on_ray_is_one_line_and_exit_2(local_ray, tmp_path, capsys):
    import yaml

    from a2a_jax.cli import main
    from a2a_jax.config import to_dict

    cfg = dataclasses.replace(tiny_eval_plan(tmp_path), max_steps=600, ray=GridConfig(workers=2))  # reach: 500 at most
    (tmp_path / "bad.yaml").write_text(yaml.safe_dump(to_dict(cfg)))
    assert main(["eval-plan", f"config={tmp_path / 'bad.yaml'}"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and re.fullmatch(r"a2a eval-plan: max_steps 600 x action_repeat 1 exceeds reach's max path "
                                          r"length 500 \(in cell '(oracle|small) reach'\)", err[0]), err


def test_collect_shards_through_two_ray_workers_equal_one_process(local_ray, tmp_path):
    from a2a_jax.config import load_config
    from a2a_jax.data.collect import CollectConfig, collect

    tiny = lambda out, *over: load_config(CollectConfig, "collect_tiny", [f"out={out}", "max_steps=10", *over])
    collect(tiny(tmp_path / "here"), log=lambda s: None)
    reports = collect(tiny(tmp_path / "ray", "ray.workers=2"), log=lambda s: None)
    assert [r.skipped for r in reports] == [False] * 3
    files = lambda root: {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*"))
                          if p.is_file() and p.name != ".lock"}
    assert files(tmp_path / "ray") == files(tmp_path / "here")  # shards and manifest, byte for byte
    assert [r.skipped for r in collect(tiny(tmp_path / "ray", "ray.workers=2"), log=lambda s: None)] == [True] * 3


@pytest.mark.slow  # TD-MPC compiles in this process and in both workers: minutes on a 2-core CPU
def test_supervise_seeds_through_two_ray_workers_equal_one_process(local_ray, tmp_path):
    from a2a_jax.config import load_config
    from a2a_jax.rl.supervise import SuperviseConfig, supervise

    over = ["seeds=[0,1]", "train_steps=200", "tdmpc.seed_steps=100", "eval_every=200", "eval_episodes=4",
            "gif_episodes=0"]
    here = supervise(load_config(SuperviseConfig, "tdmpc_tiny", over + [f"out_dir={tmp_path / 'here'}"]))
    there = supervise(load_config(SuperviseConfig, "tdmpc_tiny", over + [f"out_dir={tmp_path / 'ray'}", "ray.workers=2"]))
    assert [(r["task"], r["seed"]) for r in there] == [("pointmass", 0), ("pointmass", 1)]
    assert there == here
