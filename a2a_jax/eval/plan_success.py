"""``a2a eval-plan``: visual planning success over methods x tasks x seeds (paper Tables
"Visual Planning on MetaWorld", suboptimal data, AnimateLCM, step counts).

For each method and task, ``len(seeds) x rollouts`` envs run the closed loop of
:mod:`a2a_jax.planning.planner` together (one batched plan per ``actions_per_plan`` agent steps, official 1; the official env repeats
each action twice, ``action_repeat=2``, for at most ``max_steps=200`` agent steps; step counts are
env steps, agent steps x 2, the unit of the paper's step-count table, whose entries exceed 200). Env inits depend on
(seed, task) only, so every method faces the same initial states. Writes under ``out_dir``:
``results.jsonl`` (one row per rollout; rows of earlier runs in the same folder, and of the
``merge`` files, are kept, so separate runs make one table; with ``resume=true`` a (method, task) cell
whose rollouts are all in ``results.jsonl`` is not run again, so a killed run picks up at its
next cell), ``table.{json,csv,md,png}``
(:mod:`a2a_jax.eval.plan_tables`) and ``gifs/<method>/<task>.gif`` (achieved frame, then the
plan in use at that step, for the first ``gif_envs`` rollouts).

Every checkpoint a method needs (inverse dynamics run, in-domain run, large-model folder) is
checked before any environment is built; a missing one stops the run naming all of them.

Methods: ``mode`` is a composition mode (vanilla, indomain, pa, ipa, finetune, dreambooth) or
``oracle`` (the scripted expert's next frame as the plan: tests the IDM and the wiring).
The large model is an AnimateDiff folder (``large_kind: animatediff``, through
``ports.animatediff``), a stand-in prior folder (``large_kind: prior``, :mod:`a2a_jax.train.prior`:
the miniature benchmark's), or, for tests and CPU smoke runs, an in-domain training run
standing in for it (``large_kind: indomain``). ``codec: animatediff`` / ``prior`` is the large
model's own codec (its VAE / the prior's).
"""

from __future__ import annotations

import dataclasses
import pathlib
import time
import zlib
from typing import Callable, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from a2a_jax.composition import MODES, CompositionConfig, indomain_score_model
from a2a_jax.config import ConfigError, setting
from a2a_jax.diffusion.sampling import SamplerConfig
from a2a_jax.diffusion.schedule import schedule_from_config
from a2a_jax.envs.metaworld.env import MetaWorldConfig, PhysicsConfig, make_env
from a2a_jax.envs.metaworld.tasks import task_names
from a2a_jax.envs.wrappers import action_repeat
from a2a_jax.errors import MissingFileError
from a2a_jax.eval.plan_tables import aggregate, grid_order, markdown, merge_rows, read_rows, write_rows, write_tables
from a2a_jax.grid import Cell, CellCache, GridConfig, run_grid
from a2a_jax.parallel import device_mesh
from a2a_jax.planning.codec import CODECS, animatediff_codec, sharded_codec, standin_codec, text_embedder
from a2a_jax.planning.planner import OraclePlanner, PlanModel, VideoPlanner, closed_loop, sharded_plan_model
from a2a_jax.pretrained import (
    STACKS,
    AnimateDiffConfig,
    check_large_name,
    check_overrides,
    is_config_name,
    missing_parts,
    resolve_large,
    with_overrides,
)
from a2a_jax.prompts import prompt_table, prompts_for
from ports.render import RenderConfig

EVAL_TASKS = tuple(t for t, p in prompt_table().items() if p.eval and p.domain == "metaworld")
LARGE_KINDS = ("animatediff", "indomain", "prior")
OWN_CODECS = ("animatediff", "prior")  # codecs that belong to the large model of that kind


@dataclasses.dataclass(frozen=True)
class PlanMethod:
    name: str = "ipa"  # the table's row label
    mode: str = setting("ipa", choices=(*MODES, "oracle"))  # composition mode, or "oracle"
    guidance: float | None = None  # None: the paper's default for the mode
    prior_strength: float | None = None  # gamma of pa / ipa; None: the paper's default
    indomain: str = ""  # in-domain training run (a2a train-indomain out_dir) for indomain / pa / ipa
    indomain_ema: bool = False  # official: the online (non-EMA) in-domain weights; true: the EMA copy
    # large_kind animatediff: a large model's name (a2a_jax.pretrained.resolve_large: a stack name, animatediff |
    # animatelcm, checkpoints/<public repo>; a config name or YAML file of AnimateDiffConfig fields over the
    # AnimateDiff stack; an assembled AnimateDiffPipeline folder); large_kind indomain: an in-domain run standing
    # in for it (tests); large_kind prior: a stand-in prior folder (a2a train-prior)
    large: str = setting("animatediff", check=check_large_name)
    large_kind: str = setting("animatediff", choices=LARGE_KINDS)  # what large is: animatediff | indomain (a run) | prior (a folder)

    def composition(self) -> CompositionConfig | None:
        if self.mode == "oracle":
            return None
        return CompositionConfig(self.mode, self.guidance, self.prior_strength)


@dataclasses.dataclass(frozen=True)
class EvalPlanConfig:
    methods: tuple[PlanMethod, ...] = (PlanMethod(),)  # table rows (fields: methods[].*)
    tasks: tuple[str, ...] = setting(EVAL_TASKS, choices=task_names)  # MetaWorld tasks planned on
    seeds: tuple[int, ...] = (0, 1, 2, 3, 4)  # one table column group per seed (mean +- std)
    rollouts: int = setting(3, min=1)  # rollouts per seed and task
    max_steps: int = setting(200, min=1)  # agent steps (official TimeLimit 200), each repeated action_repeat times
    action_repeat: int = setting(2, min=1)  # official planning env (adapt2act src/env.py: mw_action_repeat=2)
    actions_per_plan: int = setting(1, min=1)  # agent steps per plan, from consecutive planned frames (official plan_count: 1)
    idm: str = "runs/idm"  # inverse dynamics run (a2a train-idm out_dir)
    codec: str = setting("animatediff", choices=CODECS)  # frames <-> latents: the large model's VAE, or standin
    # AnimateDiffConfig fields set on every method's AnimateDiff (large_kind animatediff) after its name is
    # resolved, e.g. large_overrides.latent_size=8 large_overrides.dtype=float32 (a CPU dry run)
    large_overrides: dict = setting(default_factory=dict, check=check_overrides)
    sampler: SamplerConfig = SamplerConfig(guidance=None)
    oracle_horizon: int = setting(1, min=1)  # frames ahead the oracle planner shows (mode oracle)
    render: RenderConfig = RenderConfig(height=512, width=512)
    physics: PhysicsConfig = PhysicsConfig()
    sample_seed: int = 0  # seeds the sampler's noise
    gif_envs: int = setting(1, min=0)  # rollouts per (method, task) drawn into the GIF
    out_dir: str = "outputs/eval_plan"  # results.jsonl, tables, plot and GIFs
    merge: tuple[str, ...] = ()  # other results.jsonl files to fold into the table
    resume: bool = False  # keep the (method, task) cells already complete in out_dir/results.jsonl (same settings!)
    devices: int = setting(1, min=0)  # envs split over this many devices (0: all), one torch replica each
    # the (method, task) cells over Ray workers (a2a_jax.grid, docs/cluster.md): e.g. ray.workers=2 on a 2-core
    # CPU, ray.gpus_per_cell=1 (one worker per GPU), ray.address=HOST:6379 (a cluster); default: in this process
    ray: GridConfig = GridConfig(workers=1)


# --------------------------------------------------------------------------- checks (no env work)


def has_checkpoint(run_dir: str) -> bool:
    """Whether ``run_dir`` is a run with a checkpoint that verifies."""
    from a2a_jax.checkpoints import Checkpoints

    return bool(run_dir) and (pathlib.Path(run_dir) / "config.yaml").is_file() and \
        Checkpoints(run_dir).last_good() is not None


def validate(cfg: EvalPlanConfig) -> None:
    """Raises ConfigError for bad values and FileNotFoundError naming every missing checkpoint."""
    unknown = [t for t in cfg.tasks if t not in task_names()]
    if unknown or not cfg.tasks:
        raise ConfigError(f"unknown task(s) {unknown} (or none given); valid tasks: {task_names()}")
    names = [m.name for m in cfg.methods]
    if not names or len(set(names)) != len(names):
        raise ConfigError(f"methods need distinct names, got {names}")
    if cfg.action_repeat < 1:
        raise ConfigError(f"action_repeat must be >= 1, got {cfg.action_repeat}")
    if not cfg.seeds or cfg.rollouts < 1 or cfg.max_steps < 1:
        raise ConfigError(f"need seeds, rollouts >= 1 and max_steps >= 1; got {cfg.seeds}, {cfg.rollouts}, {cfg.max_steps}")
    n_devices = len(jax.devices()) if cfg.devices == 0 else cfg.devices
    if len(cfg.seeds) * cfg.rollouts % max(n_devices, 1):
        raise ConfigError(f"{len(cfg.seeds)} seeds x {cfg.rollouts} rollouts = {len(cfg.seeds) * cfg.rollouts} envs "
                          f"do not split over devices={cfg.devices} ({n_devices}); use a multiple of {n_devices} envs")
    if cfg.codec not in CODECS:
        raise ConfigError(f"codec must be one of {CODECS}, got {cfg.codec!r}")
    if any(m.mode == "oracle" for m in cfg.methods) and cfg.actions_per_plan > cfg.oracle_horizon:
        raise ConfigError(f"actions_per_plan={cfg.actions_per_plan} exceeds the oracle's planned frames "
                          f"(oracle_horizon={cfg.oracle_horizon}); set oracle_horizon>={cfg.actions_per_plan}")
    missing = [] if has_checkpoint(cfg.idm) else [f"inverse dynamics run {cfg.idm!r} (train one: a2a train-idm)"]
    for m in cfg.methods:
        try:
            comp = m.composition()
        except ValueError as e:
            raise ConfigError(f"method {m.name!r}: {e}") from None
        if comp is None:
            continue
        if m.large_kind not in LARGE_KINDS:
            raise ConfigError(f"method {m.name!r}: large_kind must be one of {LARGE_KINDS}, got {m.large_kind!r}")
        if comp.uses_small and not has_checkpoint(m.indomain):
            missing.append(f"method {m.name!r} ({m.mode}): in-domain run {m.indomain!r} has no checkpoint "
                           "(a2a train-indomain out_dir=...)")
        if cfg.codec in OWN_CODECS and m.large_kind != cfg.codec:
            raise ConfigError(f"method {m.name!r}: codec={cfg.codec} takes the codec of a {cfg.codec} large model; "
                              f"large_kind is {m.large_kind!r} (use codec=standin)")
        if comp.uses_large or cfg.codec in OWN_CODECS:
            gone = large_missing(m, cfg.large_overrides)
            if gone:
                missing.append(f"method {m.name!r} ({m.mode}): large model {m.large_kind} {m.large!r} not found: missing "
                               + ", ".join(gone) + (" (its VAE is the codec)" if not comp.uses_large else ""))
    if missing:
        raise MissingFileError("eval-plan: missing checkpoints, nothing was run:\n  " + "\n  ".join(missing))


# ------------------------------------------------------------------------------------ models


def indomain_plan_model(run_dir: str, prompt_kind: str = "in_domain", ema: bool = False,
                        frames: int | None = None) -> PlanModel:
    """An in-domain run as a PlanModel: cond = the frame latent + the text embedding of each task's prompt
    (the run's ``data.text_encoder``: the stand-in or a CLIP text folder); ``ema`` picks the EMA
    weights over the online ones (the official planner's). ``frames``: run the same weights over
    that many frames (its convolutions and attention do not depend on the count; default: the
    run's ``model.frames``)."""
    from a2a_jax.checkpoints import load_run
    from a2a_jax.models import IndomainUNet
    from a2a_jax.train.indomain import INDOMAIN_RUN

    run = load_run(run_dir, INDOMAIN_RUN)
    model, tcfg = run.model, run.config
    params = run.state.ema_params if ema else run.state.params
    if frames is not None:
        model = IndomainUNet(dataclasses.replace(model.config, frames=frames), dtype=model.dtype)
    score = indomain_score_model(model, params, schedule_from_config(tcfg.schedule))
    embed = text_embedder(tcfg.data.text_encoder, tcfg.data.synthetic_text_len, tcfg.model.text_dim)

    def cond(latent, tasks):
        prompts = [getattr(prompts_for(t), prompt_kind) for t in tasks]
        return {"frame": latent, "text": jnp.asarray(embed(prompts))}

    return PlanModel(score, cond)


def method_large(m: PlanMethod, overrides: dict) -> AnimateDiffConfig:
    """Method ``m``'s AnimateDiff (large_kind animatediff): its named model with the run's ``large_overrides``."""
    return with_overrides(resolve_large(m.large), overrides)


def large_missing(m: PlanMethod, overrides: dict) -> list[str]:
    """What of method ``m``'s large model (with the run's ``large_overrides``) is not on disk (empty: all there)."""
    if m.large_kind == "indomain":
        return [] if has_checkpoint(m.large) else [f"in-domain run {m.large!r}"]
    if m.large_kind == "prior":
        from a2a_jax.train.prior import CONFIG_FILE, PARAMS_FILE

        return [str(pathlib.Path(m.large) / f) for f in (CONFIG_FILE, PARAMS_FILE) if not (pathlib.Path(m.large) / f).is_file()]
    if not m.large:
        return ["large (no model named)"]
    if m.large in STACKS or is_config_name(m.large) or pathlib.Path(m.large).exists():
        return missing_parts(method_large(m, overrides))  # a named file's keys were checked when the config loaded
    return [m.large]


def animatediff_plan_model(ad, prompt_kind: str = "animatediff") -> PlanModel:
    """A loaded AnimateDiff as a PlanModel: each task's AnimateDiff prompt (``prompt_kind="dreambooth"``:
    the identifier prompt, "a [D] robot arm ..."; negative prompt as the unconditional), and with a
    SparseCtrl ControlNet frame 0 conditioned on the observation latent (that frame is then dropped
    from plans)."""
    from ports.animatediff import animatediff_cond, animatediff_score_model

    def cond(latent, tasks):
        return animatediff_cond(ad, [getattr(prompts_for(t), prompt_kind) for t in tasks],
                                control_latents=latent if ad.controlnet is not None else None)

    return PlanModel(animatediff_score_model(ad), cond, leading_frames=int(ad.controlnet is not None))


def prior_plan_model(prior) -> PlanModel:
    """A loaded stand-in prior (:class:`a2a_jax.train.prior.Prior`) as a PlanModel: the frame latent
    and each task's AnimateDiff prompt (the prior's corpus caption)."""
    return PlanModel(prior.score_model, lambda latent, tasks: prior.cond([prompts_for(t).animatediff for t in tasks],
                                                                          latent))


def build_planner(cfg: EvalPlanConfig, method: PlanMethod, env, task: str, n_envs: int, models: dict, mesh, step_fn,
                  reuse: VideoPlanner | None = None):
    """The method's planner for ``n_envs`` envs of ``task``; ``reuse``: the method's VideoPlanner of
    another task, whose compiled sampler is kept (tasks only change the conditioning)."""
    comp = method.composition()
    if comp is None:
        return OraclePlanner(env, task, cfg.render, cfg.oracle_horizon, step_fn)
    if reuse is not None:
        return reuse.for_tasks([task] * n_envs)
    return VideoPlanner(comp, models.get("small"), models.get("large"), models["codec"], cfg.sampler, [task] * n_envs,
                        mesh)


def load_method(cfg: EvalPlanConfig, method: PlanMethod, mesh=None, frames: int | None = None) -> dict:
    """The method's models; AnimateDiff (and its VAE codec) as one torch replica per device of
    ``mesh`` (default: one device). ``frames``: the P frames each sample generates (the large
    model's leading conditioning frame comes on top); default: the models' own counts."""
    comp = method.composition()
    if comp is None:
        return {}
    mesh = mesh if mesh is not None else device_mesh(1)
    models = {}
    if method.large_kind == "animatediff" and (comp.uses_large or cfg.codec == "animatediff"):
        from ports.animatediff import load_animatediff_replicas

        large = method_large(method, cfg.large_overrides)
        if frames is not None:
            large = dataclasses.replace(large, num_frames=frames + bool(large.controlnet))
        ads = load_animatediff_replicas(large, mesh)
        kind = "dreambooth" if comp.mode == "dreambooth" else "animatediff"
        models["large"] = sharded_plan_model([animatediff_plan_model(ad, kind) for ad in ads], mesh)
        models["codec"] = sharded_codec([animatediff_codec(ad) for ad in ads], mesh) if cfg.codec == "animatediff" \
            else standin_codec()
    elif method.large_kind == "prior" and (comp.uses_large or cfg.codec == "prior"):
        from a2a_jax.train.prior import load_prior

        prior = load_prior(method.large)
        models["codec"] = prior.codec if cfg.codec == "prior" else standin_codec()
        if comp.uses_large:
            models["large"] = prior_plan_model(prior)
    else:
        models["codec"] = standin_codec()
        if comp.uses_large:
            models["large"] = indomain_plan_model(method.large, "animatediff", frames=frames)
    if comp.uses_small:
        models["small"] = indomain_plan_model(method.indomain, ema=method.indomain_ema, frames=frames)
    return models


# ------------------------------------------------------------------------------------- runs


def reset_key(seed: int, task: str) -> jax.Array:
    """Env-init key of (seed, task): the same for every method."""
    return jax.random.fold_in(jax.random.PRNGKey(seed), zlib.crc32(task.encode()) & 0x7FFFFFFF)


def reset_seeds(env, task: str, seeds: Sequence[int], rollouts: int):
    """One batched state: ``rollouts`` envs per seed, seed-major (B = len(seeds) x rollouts)."""
    states = [env.reset(reset_key(s, task), rollouts) for s in seeds]
    return jax.tree.map(lambda *x: jnp.concatenate(x), *states)


def plan_gif(frames: np.ndarray, plans: np.ndarray) -> np.ndarray:
    """(T+1, K, H, W, 3) achieved + (T, K, P, H, W, 3) plans -> (T+1, K·H, (1+P)·W, 3): per
    step, each env's frame then the plan drawn from it (blank after the last step)."""
    T1, K, H, W, _ = frames.shape
    P = plans.shape[2] if plans.size else 1
    plans = np.concatenate([plans, np.zeros((1, K, P, H, W, 3), np.uint8)]) if plans.size else np.zeros((T1, K, P, H, W, 3), np.uint8)
    row = np.concatenate([frames[:, :, None], plans], axis=2)  # (T+1, K, 1+P, H, W, 3)
    return row.transpose(0, 1, 3, 2, 4, 5).reshape(T1, K * H, (1 + P) * W, 3)


class PlanCells:
    """Runs (method, task) cells of one config: the inverse dynamics model loaded at the first
    cell, the current method's models and compiled sampler kept for its next task (a new method
    replaces them). Each process runs its cells through one (:func:`cell_runner`)."""

    def __init__(self, cfg: EvalPlanConfig):
        validate(cfg)
        self.cfg, self.mesh = cfg, device_mesh(cfg.devices)
        self._idm_fn = None
        self._method, self._models, self._video = None, None, None

    def run(self, method: PlanMethod, task: str, log: Callable[[str], None] = print) -> tuple[list[dict], int]:
        """One cell: ``(rows, agent steps run)``, a row per rollout; writes its GIF."""
        from a2a_jax.checkpoints import load_run
        from a2a_jax.planning.train_idm import IDM_RUN, idm_action_fn, idm_params
        from a2a_jax.video import write_video

        cfg, n = self.cfg, len(self.cfg.seeds) * self.cfg.rollouts
        if self._idm_fn is None:
            run = load_run(cfg.idm, IDM_RUN)
            self._idm_fn = idm_action_fn(run.model, idm_params(run))
        if method != self._method:
            self._method, self._models, self._video = method, None, None  # the last method's memory goes first
            self._models = load_method(cfg, method, self.mesh)
        env = make_env(MetaWorldConfig(task=task, physics=cfg.physics))
        if cfg.max_steps * cfg.action_repeat > env.max_path_length:
            raise ConfigError(f"max_steps {cfg.max_steps} x action_repeat {cfg.action_repeat} exceeds {task}'s max "
                              f"path length {env.max_path_length}")
        step = action_repeat(env, cfg.action_repeat).step
        planner = build_planner(cfg, method, env, task, n, self._models, self.mesh, step, reuse=self._video)
        self._video = planner if isinstance(planner, VideoPlanner) else None
        state = reset_seeds(env, task, cfg.seeds, cfg.rollouts)
        key = jax.random.fold_in(jax.random.PRNGKey(cfg.sample_seed), zlib.crc32(task.encode()) & 0x7FFFFFFF)
        res = closed_loop(env, planner, self._idm_fn, state, key, max_steps=cfg.max_steps, render=cfg.render,
                          record=min(cfg.gif_envs, n), mesh=self.mesh, step_fn=step, action_repeat=cfg.action_repeat,
                          actions_per_plan=cfg.actions_per_plan, log=lambda s: log(f"[eval-plan] {method.name} {task} {s}"))
        seen = prompts_for(task).seen
        rows = [{"method": method.name, "task": task, "seen": seen, "seed": int(cfg.seeds[i // cfg.rollouts]),
                 "rollout": i % cfg.rollouts, "success": bool(res.first_success[i] > 0),
                 "steps": int(res.first_success[i])} for i in range(n)]
        if cfg.gif_envs > 0:
            write_video(str(pathlib.Path(cfg.out_dir) / "gifs" / method.name / f"{task}.gif"),
                        plan_gif(res.frames, res.plans), fps=10)
        return rows, res.steps


def finished_cells(cfg: EvalPlanConfig, rows: Sequence[dict]) -> set[tuple[str, str]]:
    """The (method name, task) cells of ``cfg`` whose rollouts are all in ``rows``."""
    n = len(cfg.seeds) * cfg.rollouts
    return {(m.name, t) for m in cfg.methods for t in cfg.tasks
            if sum(r["method"] == m.name and r["task"] == t for r in rows) >= n}


def resumed_cells(cfg: EvalPlanConfig, log: Callable[[str], None]) -> tuple[list[dict], set[tuple[str, str]]]:
    """The rows of ``cfg.out_dir``'s results.jsonl and, with ``cfg.resume``, the cells they finish
    (said in ``log``); a run plans only the others."""
    path = pathlib.Path(cfg.out_dir) / "results.jsonl"
    rows = read_rows(path)
    done = finished_cells(cfg, rows) if cfg.resume else set()
    if done:
        log(f"[eval-plan] resume: keeping {len(done)} finished (method, task) cells of {path}")
    return rows, done


_RUNNER = CellCache()  # this process's PlanCells of one EvalPlanConfig, kept across its cells


def cell_runner(cfg: EvalPlanConfig) -> PlanCells:
    """This process's cell runner of ``cfg`` (its loaded models and compiled sampler kept across cells)."""
    return _RUNNER.get(cfg, lambda: PlanCells(cfg))


def release_cell_runner() -> None:
    """Drops this process's cell runner (its models) once its grid is done."""
    _RUNNER.clear()


def plan_cell(cfg: EvalPlanConfig, method: PlanMethod, task: str, log: Callable[[str], None]) -> tuple[list[dict], int, float]:
    """One (method, task) cell, wherever it runs: ``(rows, agent steps, seconds)``; writes its GIF."""
    t0 = time.perf_counter()
    rows, steps = cell_runner(cfg).run(method, task, log)
    return rows, steps, time.perf_counter() - t0


def evaluate(cfg: EvalPlanConfig, log: Callable[[str], None] = print) -> dict:
    """Runs every method on every task (see the module docstring) as a grid of (method, task) cells
    (:mod:`a2a_jax.grid`, ``cfg.ray``); the rows are written here as each cell ends. Returns the merged table."""
    validate(cfg)
    out = pathlib.Path(cfg.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    own, done = resumed_cells(cfg, log)
    rows = merge_rows(*[read_rows(p) for p in cfg.merge], own)
    cells = [Cell((m.name, t), plan_cell, (cfg, m, t), group=m.name)
             for m in cfg.methods for t in cfg.tasks if (m.name, t) not in done]
    names = [m.name for m in cfg.methods]

    def on_done(cell: Cell, result) -> dict:
        nonlocal rows
        new, steps, seconds = result
        rows = grid_order(merge_rows(rows, new), names, cfg.tasks)  # whichever cell ends first
        write_rows(out / "results.jsonl", rows)
        return {"succeeded": f"{sum(r['success'] for r in new)}/{len(new)}", "steps": steps, "seconds": round(seconds, 1)}

    try:
        run_grid(cells, cfg.ray, on_done, tag="eval-plan", log=log, done_before=len(done))
    finally:
        release_cell_runner()  # this process's models (where cells ran here) go with the grid
    table = aggregate(rows)
    write_tables(table, out, log)
    log(markdown(table))
    return table
