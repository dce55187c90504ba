"""The paper's MetaWorld experiment in miniature (``a2a quickstart``; GPU size:
``a2a quickstart config=miniature_gpu``): a stand-in "internet" prior trained here on a corpus
of all 50 MetaWorld tasks in another visual domain, adapted with a few in-domain demos of the
seen tasks, evaluated on seen and unseen tasks.

Stages, each under ``out_dir`` and reused when it is complete (the run says what it reuses):

1. ``demos/``: corner2 demos of every task (seen and unseen): expert and suboptimal episodes
   (``a2a collect``; suboptimal = the expert's action with probability ``demos.p_expert``, else
   random, as the paper's suboptimal agent). Only the seen tasks' demos adapt anything; the
   unseen tasks' demos are the ground truth of the video metrics.
2. ``indomain/``: the in-domain model (``a2a train-indomain``) on codec latents of the seen
   tasks' successful episodes; ``idm/``: the inverse dynamics model (``a2a train-idm``, config
   ``idm_miniature``: early fusion, frame pairs up to 8 steps apart, as the plans' frames are) on
   the seen tasks' expert and suboptimal episodes.
3. ``prior_finetuned/``: the prior trained on further on the same in-domain clips (its own
   prompts), the paper's "direct finetuning".
4. ``plan/``: closed-loop planning success per method (``a2a eval-plan``: in-domain only,
   prior only, PA, IPA, finetuned prior), the paper's table layout, mean ± std over seeds,
   GIFs of frame | plan and a PNG strip of each; ``scores/``: per method the Video-TADPoLe
   policy-discrimination margin (expert − suboptimal episode, mean per-step reward, success
   bonus off) and the continued-denoising error (pixel MSE of the denoised frames against the
   real ones, noise level 700, 10 DDIM steps) on every task, mean ± std over ``scores.seeds``.

A killed run resumes: collection skips finished shards, trainers restore their newest
checkpoint, planning and scores skip the (method, task) cells already written. A stage folder
made with other settings is refused, naming the folder (remove it, or pick another out_dir).
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import pathlib
import time
from typing import Callable, Sequence

import jax
import numpy as np

from a2a_jax.config import load_config, setting, to_dict
from a2a_jax.data.collect import CollectConfig, PolicySpec
from a2a_jax.diffusion.sampling import SamplerConfig
from a2a_jax.errors import UserError
from a2a_jax.eval.generate import ContinuedConfig
from a2a_jax.eval.paired import paired_report, select_unseen_tasks
from a2a_jax.eval.plan_success import EvalPlanConfig, PlanMethod
from a2a_jax.eval.plan_tables import mean_std_cell, sample_std
from a2a_jax.eval.prior_domain import (
    DATASETS,
    PriorDomainConfig,
    domain_report,
    domain_settings,
    measure_dataset,
    save_errors,
    saved_errors,
)
from a2a_jax.grid import Cell, GridConfig, run_grid
from a2a_jax.run_folder import atomic_write_text
from a2a_jax.tables import markdown_table
from a2a_jax.video import pixel_mse
from ports.render import RenderConfig

# the table's method rows: label -> composition mode (paper Table "Visual Planning on MetaWorld")
METHODS = {"indomain": "In-Domain-Only", "vanilla": "Prior Only", "pa": "Prob. Adaptation",
           "ipa": "Inverse Prob. Adaptation", "finetune": "Finetuned Prior", "oracle": "Oracle"}
PAPER_METHODS = ("indomain", "vanilla", "pa", "ipa", "finetune")  # the paper's rows; oracle: the unseen-task pilot's


def _tasks():
    from a2a_jax.envs.metaworld.tasks import task_names

    return task_names()


@dataclasses.dataclass(frozen=True)
class DemoConfig:
    expert_episodes: int = setting(4, min=1)  # per task
    suboptimal_episodes: int = setting(4, min=1)  # per task
    p_expert: float = setting(0.3, min=0, max=1)  # the suboptimal agent's expert actions (paper: 30%)
    max_steps: int = setting(100, min=1)  # env steps per episode
    batch_size: int = setting(4, min=1)  # envs simulated together


@dataclasses.dataclass(frozen=True)
class PlanningConfig:
    seeds: tuple[int, ...] = (0, 1)  # table mean +- std over these
    rollouts: int = setting(2, min=1)  # per seed and task
    max_steps: int = setting(100, min=1)  # agent steps per rollout (each action repeated action_repeat times)
    action_repeat: int = setting(2, min=1)  # env steps per agent step (official planning env: 2)
    actions_per_plan: int = setting(8, min=1)  # agent steps per plan: a whole 8-frame plan (official plan_count: 1; the GPU size's)
    ddim_steps: int = setting(10, min=1)  # paper: 25


@dataclasses.dataclass(frozen=True)
class ScoresConfig:
    seeds: tuple[int, ...] = (0, 1)  # noise draws of the discrimination and continued-denoising scores
    episodes: int = setting(1, min=1)  # expert / suboptimal episode pairs per task (discrimination)
    clips: int = setting(4, min=1)  # real clips per task (continued denoising)
    noise_level: int = setting(700, min=1, max=999)  # TADPoLe's (MetaWorld: 700)
    stride: int = setting(4, min=1)  # TADPoLe window stride
    video_steps: int = setting(48, min=1)  # discrimination: the first steps of each episode (shorter: the shortest's)
    continued: ContinuedConfig = ContinuedConfig()


@dataclasses.dataclass(frozen=True)
class MiniatureConfig:
    seen_tasks: tuple[str, ...] = setting(("door-close", "reach"), choices=_tasks)  # adapted on (prompts.yaml seen)
    unseen_tasks: tuple[str, ...] = setting(("drawer-close", "button-press"), choices=_tasks)  # evaluated only
    render: RenderConfig = RenderConfig(height=64, width=64, fast=True)  # the prior's frame size
    demos: DemoConfig = DemoConfig()
    prior: str = ""  # a prior folder (a2a train-prior); "" = the one shipped in the package
    indomain: str = "indomain_miniature"  # config name or path of the in-domain model (the prior's frames, latents)
    indomain_steps: int = setting(1000, min=1)  # in-domain model training steps (batch: its config's)
    indomain_clips: int = setting(256, min=1)  # clips in its latent cache (and the finetuning set)
    idm: str = "idm_miniature"  # config name or path of the inverse dynamics model
    idm_epochs: int = setting(40, min=1)  # inverse dynamics epochs
    finetune_steps: int = setting(100, min=1)  # direct finetuning steps of the prior
    finetune_batch: int = setting(4, min=1)  # its clips per step
    # table rows; "oracle" (the scripted expert's frames as the plan, through the IDM) is the unseen-task pilot's
    methods: tuple[str, ...] = setting(PAPER_METHODS, choices=tuple(METHODS))
    planning: PlanningConfig = PlanningConfig()
    scores: ScoresConfig = ScoresConfig()
    # the prior's own-domain table (a2a_jax.eval.prior_domain; its two datasets are cells of the grid), first in the
    # printed tables; corpus: the prior's corpus config
    prior_domain: PriorDomainConfig = PriorDomainConfig()
    ray: GridConfig = GridConfig()  # the stages and cells over Ray workers (a2a_jax.grid; default: a CPU's cores up to 4, 1 on an accelerator)
    out_dir: str = "outputs/quickstart"  # every stage's folder, table.md

    @property
    def tasks(self) -> tuple[str, ...]:
        return self.seen_tasks + self.unseen_tasks


def validate(cfg: MiniatureConfig) -> None:
    """UserError naming the first bad value (before any env or model work)."""
    from a2a_jax.envs.metaworld.tasks import task_names
    from a2a_jax.prompts import prompts_for
    from a2a_jax.train.indomain import IndomainTrainConfig

    bad = [t for t in cfg.tasks if t not in task_names()]
    if bad or not cfg.seen_tasks or len(set(cfg.tasks)) != len(cfg.tasks):
        raise UserError(f"seen_tasks / unseen_tasks: unknown or repeated task(s) {bad or list(cfg.tasks)} (or no "
                        f"seen task); valid tasks: {task_names()}")
    wrong = [t for t in cfg.seen_tasks if not prompts_for(t).seen] + [t for t in cfg.unseen_tasks if prompts_for(t).seen]
    if wrong:
        raise UserError(f"tasks {wrong} sit on the wrong side of the paper's seen/unseen split (configs/prompts.yaml); "
                        "move them to the other list")
    unknown = [m for m in cfg.methods if m not in METHODS]
    if unknown or not cfg.methods:
        raise UserError(f"methods: unknown {unknown} (or none); choose from {list(METHODS)}")
    if min(cfg.indomain_steps, cfg.idm_epochs, cfg.planning.rollouts, cfg.planning.max_steps,
           cfg.scores.episodes, cfg.scores.clips) < 1 or not cfg.planning.seeds or not cfg.scores.seeds:
        raise UserError("indomain_steps, idm_epochs, planning.rollouts/max_steps, scores.episodes/clips must be >= 1 "
                        "and planning.seeds / scores.seeds non-empty")
    frames = load_config(IndomainTrainConfig, cfg.indomain).model.frames
    if cfg.planning.actions_per_plan > frames:
        raise UserError(f"planning.actions_per_plan={cfg.planning.actions_per_plan} exceeds the {frames} frames "
                        f"the in-domain model ({cfg.indomain}) plans; set planning.actions_per_plan<={frames}")
    if cfg.demos.expert_episodes < 1 or cfg.demos.suboptimal_episodes < 1:
        raise UserError("demos.expert_episodes and demos.suboptimal_episodes must be >= 1 (the discrimination "
                        "margin compares both)")


# ------------------------------------------------------------------------------ stages


def _digest(settings: dict) -> str:
    return hashlib.sha256(json.dumps(settings, sort_keys=True, default=str).encode()).hexdigest()[:16]


def changed_keys(old: dict, new: dict, prefix: str = "") -> list[str]:
    """Dotted paths of the leaves that differ between two nested settings dicts."""
    out = []
    for k in sorted(set(old) | set(new)):
        a, b = old.get(k), new.get(k)
        if isinstance(a, dict) and isinstance(b, dict):
            out += changed_keys(a, b, f"{prefix}{k}.")
        elif a != b:
            out.append(prefix + k)
    return out


class Stage:
    """A folder made by one step of the pipeline; ``<out_dir>/stages/<folder>.json`` records the
    settings that made it and whether it finished. ``done()``: finished with these settings (reuse it);
    a folder made with other settings is refused."""

    def __init__(self, path: pathlib.Path, settings: dict):
        self.path, self.settings, self.marker = path, settings, path.parent / "stages" / f"{path.name}.json"

    def done(self) -> bool:
        if not self.marker.is_file():
            return False
        saved = json.loads(self.marker.read_text())
        if saved["digest"] != _digest(self.settings):
            changed = changed_keys(saved["settings"], json.loads(json.dumps(self.settings, default=str)))
            raise UserError(f"{self.path} was made with other settings (changed: {changed}); remove that folder to "
                            "rebuild it, or set out_dir= to a new folder")
        return bool(saved["done"])

    def mark(self, done: bool) -> None:
        atomic_write_text(self.marker, json.dumps({"digest": _digest(self.settings), "settings": self.settings,
                                                   "done": done}, default=str, indent=1))


def collect_demos(cfg: MiniatureConfig, out: pathlib.Path, log) -> pathlib.Path:
    from a2a_jax.data.collect import collect

    d = cfg.demos
    demos = out / "demos"
    reports = collect(CollectConfig(out=str(demos), tasks=cfg.tasks, batch_size=d.batch_size, max_steps=d.max_steps,
                                    render=cfg.render,
                                    policies=(PolicySpec("expert", 1.0, d.expert_episodes),
                                              PolicySpec("suboptimal", d.p_expert, d.suboptimal_episodes))),
                      log=log)
    skipped = sum(r.skipped for r in reports)
    if skipped:
        log(f"reusing {skipped} of {len(reports)} demo shards in {demos}")
    return demos


def indomain_config(cfg: MiniatureConfig, out: pathlib.Path):
    """The resolved ``IndomainTrainConfig`` of the ``indomain/`` stage."""
    from a2a_jax.train.indomain import IndomainTrainConfig

    ind = load_config(IndomainTrainConfig, cfg.indomain)
    return dataclasses.replace(ind, data=dataclasses.replace(ind.data, path=str(out / "indomain" / "latents.npz")),
                               steps=cfg.indomain_steps, out_dir=str(out / "indomain"), resume=True,
                               sample_every=0, log_every=max(1, cfg.indomain_steps // 5),
                               ckpt_every=max(1, cfg.indomain_steps // 3))


def train_indomain(cfg: MiniatureConfig, demos: pathlib.Path, out: pathlib.Path, codec) -> None:
    """The in-domain model on codec latents of the seen tasks' successful episodes (cache built once)."""
    from a2a_jax.data.latents import save_latent_cache
    from a2a_jax.data.loaders import Demos
    from a2a_jax.planning.codec import latent_cache_from_demos
    from a2a_jax.train.indomain import train

    ind = indomain_config(cfg, out)
    cache = pathlib.Path(ind.data.path)
    if not len(Demos(demos).episodes(cfg.seen_tasks, ["expert"], success_only=True)):
        raise UserError(f"no expert demo of the seen tasks {list(cfg.seen_tasks)} in {demos} reached success within "
                        f"demos.max_steps={cfg.demos.max_steps}; raise demos.max_steps (and remove {demos})")
    if not cache.is_file():
        cache.parent.mkdir(parents=True, exist_ok=True)
        clips = latent_cache_from_demos(str(demos), codec, frames=ind.model.frames, clips=cfg.indomain_clips,
                                        text_len=ind.data.synthetic_text_len, text_dim=ind.model.text_dim,
                                        text_encoder=ind.data.text_encoder, tasks=cfg.seen_tasks, seed=0)
        save_latent_cache(cache, clips)
    train(ind)


def idm_config(cfg: MiniatureConfig, demos: pathlib.Path, out: pathlib.Path):
    """The resolved ``IDMTrainConfig`` of the ``idm/`` stage (trained on the seen tasks of ``demos``)."""
    from a2a_jax.planning.train_idm import IDMTrainConfig

    idm = load_config(IDMTrainConfig, cfg.idm)
    return dataclasses.replace(idm, data=dataclasses.replace(idm.data, path=str(demos), tasks=cfg.seen_tasks),
                               model=dataclasses.replace(idm.model, conv=dataclasses.replace(
                                   idm.model.conv, image_size=cfg.render.height)),
                               epochs=cfg.idm_epochs, out_dir=str(out / "idm"), resume=True)


def train_inverse_dynamics(cfg: MiniatureConfig, demos: pathlib.Path, out: pathlib.Path) -> None:
    from a2a_jax.planning.train_idm import train_idm

    train_idm(idm_config(cfg, demos, out))


def finetune(cfg: MiniatureConfig, prior, demos: pathlib.Path, out: pathlib.Path) -> None:
    """Direct finetuning: the prior trained ``finetune_steps`` more on the seen tasks' clips (its
    codec, its captions; :func:`a2a_jax.train.prior.finetune_prior`), exported to ``prior_finetuned/prior``."""
    from a2a_jax.train.prior import finetune_prior, indomain_clips, save_prior

    clips = indomain_clips(demos, prior, cfg.indomain_clips, tasks=cfg.seen_tasks, seed=1)
    tuned = finetune_prior(prior, clips, out / "prior_finetuned" / "run", steps=cfg.finetune_steps,
                           batch_size=cfg.finetune_batch, resume=True)
    save_prior(tuned, out / "prior_finetuned" / "prior")


# ----------------------------------------------------------------------------- evaluation


def plan_methods(cfg: MiniatureConfig, prior: str, out: pathlib.Path) -> tuple[PlanMethod, ...]:
    """The eval-plan methods: the prior folder is the large model (``large_kind: prior``)."""
    large = {m: str(out / "prior_finetuned" / "prior") if m == "finetune" else prior for m in cfg.methods}
    return tuple(PlanMethod(METHODS[m], m, indomain=str(out / "indomain"), large=large[m], large_kind="prior")
                 for m in cfg.methods)


def plan_method(cfg: MiniatureConfig, prior: str, mode: str) -> PlanMethod:
    """The eval-plan method of table row ``mode`` (:func:`plan_methods`)."""
    return next(m for m in plan_methods(cfg, prior, pathlib.Path(cfg.out_dir)) if m.mode == mode)


def plan_config(cfg: MiniatureConfig, methods: Sequence[PlanMethod], out: pathlib.Path) -> EvalPlanConfig:
    p = cfg.planning
    return EvalPlanConfig(methods=tuple(methods), tasks=cfg.tasks, seeds=p.seeds, rollouts=p.rollouts,
                          max_steps=p.max_steps, action_repeat=p.action_repeat, actions_per_plan=p.actions_per_plan,
                          oracle_horizon=p.actions_per_plan, idm=str(out / "idm"), codec="prior", resume=True,
                          sampler=SamplerConfig(num_steps=p.ddim_steps, guidance=None), render=cfg.render,
                          out_dir=str(out / "eval" / "plan"))


def job_plan(cfg: MiniatureConfig, prior: str, mode: str, task: str, log) -> list[dict]:
    """One (method, task) cell of closed-loop planning (``a2a eval-plan``'s): its rollout rows;
    writes its GIF and the GIF's PNG strip."""
    from a2a_jax.eval.plan_success import cell_runner

    out = pathlib.Path(cfg.out_dir)
    method = plan_method(cfg, prior, mode)
    pc = plan_config(cfg, (method,), out)  # its own checks only: other methods' models may not exist yet
    rows, _ = cell_runner(pc).run(method, task, log)
    strip_png(pathlib.Path(pc.out_dir) / "gifs" / method.name / f"{task}.gif")
    return rows


def strip_png(gif: pathlib.Path, count: int = 6) -> pathlib.Path:
    """``count`` evenly spaced frames of a frame | plan GIF stacked top to bottom, as ``<gif>.png``."""
    import imageio.v2 as imageio

    frames = imageio.mimread(gif)
    pick = np.linspace(0, len(frames) - 1, min(count, len(frames))).round().astype(int)
    path = gif.with_suffix(".png")
    imageio.imwrite(path, np.concatenate([np.asarray(frames[i])[..., :3] for i in pick], axis=0))
    return path


def reward_models(comp, models: dict, tasks: Sequence[str]) -> dict:
    """``{task: RewardModel}``: the TADPoLe reward model of a method
    (:func:`a2a_jax.rewards.tadpole.composed_reward_model`) per task, each model conditioned as
    planning conditions it (frame latent before the window + the task's prompt). They share one
    composed score, so the method's window scorer compiles once for all tasks."""
    from a2a_jax.rewards.tadpole import composed_reward_model

    small, large = models.get("small"), models.get("large")
    base = composed_reward_model(comp, small and small.score, large and large.score,
                                 small_text=np.zeros((1, 1, 1)), large_cond=lambda m: None)

    def make_cond(task, prev):
        names = (task,) * prev.shape[0]
        return {name: m.cond(prev, names) for name, m in (("small", small), ("large", large))
                if m is not None and (comp.uses_small if name == "small" else comp.uses_large)}

    return {task: dataclasses.replace(base, make_cond=functools.partial(make_cond, task)) for task in tasks}


def method_scores(cfg: MiniatureConfig, method: PlanMethod, demos, small_frames: int, log) -> dict:
    """``{task: {"margin": {str(seed): value}, "continued_mse": {str(seed): value}}}`` of one method."""
    from a2a_jax.eval.generate import VideoGenerator
    from a2a_jax.eval.plan_success import load_method
    from a2a_jax.eval.video_quality import real_clips
    from a2a_jax.rewards.discriminate import Setting, discrimination_grid
    from a2a_jax.rewards.tadpole import TadpoleConfig

    s = cfg.scores
    comp = method.composition()
    models = load_method(EvalPlanConfig(methods=(method,), codec="prior"), method)
    codec = models["codec"]
    gen = VideoGenerator(comp, models.get("small"), models.get("large"), codec,
                         SamplerConfig(num_steps=cfg.planning.ddim_steps, guidance=None), s.continued)
    tad = TadpoleConfig(context_window=small_frames, stride=s.stride, noise_level=s.noise_level, sparse_scale=0.0)
    setting = Setting(small_frames, s.stride, s.noise_level)
    out, rewards = {}, reward_models(comp, models, cfg.tasks)
    for task in cfg.tasks:
        model = rewards[task]
        eps = {p: demos.episodes([task], [p]) for p in ("expert", "suboptimal")}
        # every video of the task cut to one length (one reward compile per task): the first video_steps steps
        steps = min([s.video_steps] + [int(e.length[i]) for e in eps.values() for i in range(min(s.episodes, len(e)))])
        videos = {p: [codec.encode(e.frames[i:i + 1, :steps + 1])[0] for i in range(min(s.episodes, len(e)))]
                  for p, e in eps.items()}
        clips, names = real_clips(demos, [task], s.clips, gen.clip_frames, seed=0)
        margin, mse = {}, {}
        for seed in s.seeds:
            key = jax.random.fold_in(jax.random.key(seed), 1)
            rows = [discrimination_grid(model, tad, ex, po, [setting], jax.random.fold_in(key, i), repeats=1)[0]
                    for i, (ex, po) in enumerate(zip(videos["expert"], videos["suboptimal"]))]
            margin[str(seed)] = float(np.mean([r["margin"] for r in rows]))
            denoised, _ = gen.continued(clips, names, jax.random.fold_in(jax.random.key(seed), 2))
            mse[str(seed)] = pixel_mse(denoised, clips)
        out[task] = {"margin": margin, "continued_mse": mse}
        log(f"[scores] {method.name} {task}: margin {np.mean(list(margin.values())):+.3f}, "
            f"continued-denoising MSE {np.mean(list(mse.values())):.4f}")
    return out


def reference_errors(cfg: MiniatureConfig, codec, demos, clip_frames: int) -> dict:
    """The continued-denoising error's two references on the same real clips, per task:
    ``Codec round trip`` (the clip encoded and decoded: the floor any method's plan has) and
    ``No motion`` (frame 0, through the codec, held for every frame: a model that predicts no motion)."""
    from a2a_jax.eval.video_quality import real_clips

    out = {"Codec round trip": {}, "No motion (frame 0 held)": {}}
    for task in cfg.tasks:
        clips, _ = real_clips(demos, [task], cfg.scores.clips, clip_frames, seed=0)
        decoded = np.asarray(codec.decode(codec.encode(clips)))
        held = np.repeat(decoded[:, :1], clip_frames, axis=1)
        for name, video in (("Codec round trip", decoded), ("No motion (frame 0 held)", held)):
            value = pixel_mse(video, clips)
            out[name][task] = {"continued_mse": {str(s): value for s in cfg.scores.seeds}}
    return out


def job_scores(cfg: MiniatureConfig, prior: str, mode: str, log) -> dict:
    """One method's discrimination margins and continued-denoising errors on every task (:func:`method_scores`)."""
    from a2a_jax.data.loaders import Demos

    out = pathlib.Path(cfg.out_dir)
    return method_scores(cfg, plan_method(cfg, prior, mode), Demos(out / "demos"), indomain_config(cfg, out).model.frames, log)


def _cell(values: Sequence[float], fmt: str) -> str:
    return mean_std_cell(float(np.mean(values)), sample_std(values), fmt)


def unseen_rule(plan: dict, cfg: MiniatureConfig) -> str:
    """The unseen-task rule (:func:`a2a_jax.eval.paired.select_unseen_tasks`) on this run's planning
    table, as a line: which of ``cfg.unseen_tasks`` the oracle solves while in-domain only does not."""
    chosen = select_unseen_tasks(plan, cfg.unseen_tasks, len(cfg.unseen_tasks), METHODS["oracle"], METHODS["indomain"])
    return (f"unseen-task rule (oracle >= 75% and in-domain only < 100%): of {', '.join(cfg.unseen_tasks)}, "
            f"{len(chosen)} qualify: {', '.join(chosen) or 'none'}")


def score_table(results: dict, cfg: MiniatureConfig, key: str, title: str, fmt: str) -> str:
    """Methods (and references) x tasks (seen marked *) + seen / unseen means, mean ± sample std
    over score seeds; rows without ``key`` are left out."""
    head = [title] + [t + "*" for t in cfg.seen_tasks] + list(cfg.unseen_tasks) + ["seen", "unseen"]
    rows = [head]
    for name, per_task in results.items():
        if key not in per_task[cfg.tasks[0]]:
            continue
        per_seed = lambda tasks: [float(np.mean([per_task[t][key][str(s)] for t in tasks])) for s in cfg.scores.seeds]
        cells = [_cell(list(per_task[t][key].values()), fmt) for t in cfg.tasks]
        sets = [_cell(per_seed(ts), fmt) if ts else "n/a" for ts in (cfg.seen_tasks, cfg.unseen_tasks)]
        rows.append([name] + cells + sets)
    return markdown_table(rows)


# ------------------------------------------------------------------------------------- run


def untrained_run(cfg, out_dir: str | pathlib.Path) -> pathlib.Path:
    """A run folder of the in-domain trainer config ``cfg`` (``config.yaml`` + checkpoint 0) holding
    its random initialisation: a prior of the right shapes for tests and benchmarks (it plans noise)."""
    import yaml

    from a2a_jax.checkpoints import Checkpoints
    from a2a_jax.train.indomain import indomain_model, init_key, init_state

    run = pathlib.Path(out_dir)
    run.mkdir(parents=True, exist_ok=True)
    state = init_state(init_key(cfg.seed), model=indomain_model(cfg), optim=cfg.optim, text_len=cfg.data.synthetic_text_len)
    (run / "config.yaml").write_text(yaml.safe_dump(to_dict(dataclasses.replace(cfg, out_dir=str(run))), sort_keys=False))
    store = Checkpoints(run)
    store.save(0, state)
    store.close()
    return run


def resolve_prior(cfg: MiniatureConfig):
    """``(folder, Prior)`` of ``cfg.prior`` (the shipped prior when empty); UserError when unusable."""
    from a2a_jax.train.prior import DEFAULT_PRIOR, load_prior

    path = str(cfg.prior or DEFAULT_PRIOR)
    prior = load_prior(path)
    size = prior.config.frame_size
    if (cfg.render.height, cfg.render.width) != (size, size):
        raise UserError(f"render is {cfg.render.height}x{cfg.render.width}, the prior {path} codes {size}x{size} frames; "
                        f"set render.height={size} render.width={size}")
    from a2a_jax.train.indomain import IndomainTrainConfig

    latent, mine = prior.config.model.latent_size, load_config(IndomainTrainConfig, cfg.indomain).model.latent_size
    if mine != latent:
        raise UserError(f"the in-domain model ({cfg.indomain}) plans {mine}x{mine} latents, the prior {path} "
                        f"{latent}x{latent}; pass indomain= a config with model.latent_size: {latent} "
                        f"(e.g. indomain_miniature32 for a 32x32 prior)")
    return path, prior


def run_settings(config) -> dict:
    """A trainer config as a stage depends on it: without where it runs (``out_dir``, ``resume``,
    ``data.path``: all under the miniature's ``out_dir``), so a moved ``out_dir`` keeps its stages."""
    d = to_dict(config)
    for key in ("out_dir", "resume"):
        d.pop(key, None)
    d["data"] = {k: v for k, v in d["data"].items() if k != "path"}
    return d


def stage_settings(cfg: MiniatureConfig, prior_path: str, prior, out: pathlib.Path) -> dict[str, dict]:
    """What each stage folder under ``out`` depends on, by content: ``{folder: settings}``; a folder
    made otherwise is refused. The in-domain model depends on the prior's codec only, the
    finetuned prior and the evaluation on its weights (their sha256)."""
    from a2a_jax.train.prior import prior_digest

    demos = {"tasks": cfg.tasks, "render": to_dict(cfg.render), "demos": to_dict(cfg.demos)}
    seen = {**demos, "seen": cfg.seen_tasks}
    weights = {**seen, "prior": prior_digest(prior_path)}
    codec = {"frame_size": prior.config.frame_size, "codec_factor": prior.config.codec_factor}
    indomain = {"config": run_settings(indomain_config(cfg, out)), "clips": cfg.indomain_clips}
    idm = {"config": run_settings(idm_config(cfg, out / "demos", out))}
    finetuned = {"steps": cfg.finetune_steps, "batch": cfg.finetune_batch, "clips": cfg.indomain_clips}
    return {"demos": demos, "indomain": {**seen, "codec": codec, **indomain}, "idm": {**seen, **idm},
            "prior_finetuned": {**weights, **finetuned},
            "eval": {**weights, "planning": to_dict(cfg.planning), "scores": to_dict(cfg.scores), "indomain": indomain,
                     "idm": idm, "finetune": finetuned}}


def job_demos(cfg: MiniatureConfig, log) -> None:
    collect_demos(cfg, pathlib.Path(cfg.out_dir), log)


def job_indomain(cfg: MiniatureConfig, prior: str, log) -> None:
    from a2a_jax.train.prior import load_prior

    out = pathlib.Path(cfg.out_dir)
    train_indomain(cfg, out / "demos", out, load_prior(prior).codec)


def job_idm(cfg: MiniatureConfig, log) -> None:
    out = pathlib.Path(cfg.out_dir)
    train_inverse_dynamics(cfg, out / "demos", out)


def job_finetune(cfg: MiniatureConfig, prior: str, log) -> None:
    from a2a_jax.train.prior import load_prior

    out = pathlib.Path(cfg.out_dir)
    finetune(cfg, load_prior(prior), out / "demos", out)


def job_prior_domain(cfg: MiniatureConfig, prior: str, dataset: str, log) -> dict:
    """The prior's errors on one held-out dataset of its own domain (:mod:`a2a_jax.eval.prior_domain`)."""
    from a2a_jax.train.prior import load_prior

    return measure_dataset(cfg.prior_domain, load_prior(prior), dataset, pathlib.Path(cfg.out_dir) / "prior_domain", log)


STAGES = {"demos": "demos", "indomain": "in-domain model", "idm": "inverse dynamics model",
          "prior_finetuned": "finetuned prior"}


def method_needs(cfg: MiniatureConfig, mode: str) -> tuple[str, ...]:
    """The stage folders a method's planning and scores wait for."""
    comp = PlanMethod(mode=mode).composition()  # None: the oracle, which plans with the IDM only
    return ("idm",) + (("indomain",) if comp and comp.uses_small else ()) + (("prior_finetuned",) if mode == "finetune" else ())


def needed_stages(cfg: MiniatureConfig) -> tuple[str, ...]:
    """The stage folders the table's methods read, in :data:`STAGES` order (the oracle pilot's: the
    demos and the IDM, no video model)."""
    needed = {"demos"}.union(*(method_needs(cfg, m) for m in cfg.methods))
    return tuple(name for name in STAGES if name in needed)


def miniature_cells(cfg: MiniatureConfig, prior: str, todo_stages: Sequence[str],
                    todo_cells: Sequence[tuple[str, str]], todo_scores: Sequence[str],
                    todo_domain: Sequence[str] = ()) -> list[Cell]:
    """The grid of what is left: the prior's own-domain datasets ``("prior_domain", dataset)``, stage
    folders (key ``(folder,)``), planning cells ``("plan", mode, task)``, score methods ``("scores",
    mode)``, each after the stages it reads."""
    demos = (("demos",),)
    stage_cells = {"demos": Cell(("demos",), job_demos, (cfg,)),
                   "indomain": Cell(("indomain",), job_indomain, (cfg, prior), demos),
                   "idm": Cell(("idm",), job_idm, (cfg,), demos),
                   "prior_finetuned": Cell(("prior_finetuned",), job_finetune, (cfg, prior), demos)}
    needs = lambda mode: tuple((s,) for s in method_needs(cfg, mode))
    return ([stage_cells[s] for s in todo_stages[:1]]  # the first stage (the demos) first: the other stages wait for it
            + [Cell(("prior_domain", name), job_prior_domain, (cfg, prior, name)) for name in todo_domain]
            + [stage_cells[s] for s in todo_stages[1:]]
            + [Cell(("plan", mode, task), job_plan, (cfg, prior, mode, task), needs(mode), f"plan {mode}")
               for mode, task in todo_cells]
            + [Cell(("scores", mode), job_scores, (cfg, prior, mode), needs(mode), f"scores {mode}")
               for mode in todo_scores])


def run_miniature(cfg: MiniatureConfig, log: Callable[[str], None] = functools.partial(print, flush=True)) -> dict:
    """Every stage (module docstring) as one grid of cells over ``cfg.ray``'s workers
    (:mod:`a2a_jax.grid`); prints and returns ``{"plan": table, "scores": ..., "markdown": str}``."""
    from a2a_jax.data.loaders import Demos
    from a2a_jax.eval.plan_success import release_cell_runner, resumed_cells
    from a2a_jax.eval.plan_tables import aggregate, grid_order, markdown, merge_rows, write_rows, write_tables

    validate(cfg)
    t0 = time.perf_counter()
    out = pathlib.Path(cfg.out_dir)
    prior_path, prior = resolve_prior(cfg)
    say = lambda m: log(f"[quickstart] {m}")
    domain_dir, domain_keys = out / "prior_domain", domain_settings(cfg.prior_domain, prior_path)
    own_domain, domain_text = saved_errors(domain_dir, domain_keys), ""
    if own_domain is not None:
        say(f"reusing the prior's own-domain errors: {domain_dir / 'errors.json'}")
        domain_text = domain_report(cfg.prior_domain, prior, own_domain)
        log(domain_text)
    todo_domain = () if own_domain is not None else DATASETS
    own_domain = own_domain or {}
    settings = stage_settings(cfg, prior_path, prior, out)
    stages = {name: Stage(out / name, settings[name]) for name in needed_stages(cfg)}
    finished = [name for name, st in stages.items() if st.done()]
    for name in finished:
        say(f"reusing {STAGES[name]}: {stages[name].path}")
    reused = [STAGES[name] for name in finished]
    todo_stages = [name for name in stages if name not in finished]
    ev = Stage(out / "eval", settings["eval"])
    if ev.done():
        reused.append("evaluation")
    for st in [stages[name] for name in todo_stages] + [ev]:
        st.mark(False)
    pc = plan_config(cfg, plan_methods(cfg, prior_path, out), out)
    results = pathlib.Path(pc.out_dir) / "results.jsonl"
    rows, kept = resumed_cells(pc, say)
    cells = [(m, t) for m in cfg.methods for t in cfg.tasks if (METHODS[m], t) not in kept]
    score_dir = out / "eval" / "scores"
    scored = [m for m in cfg.methods if m != "oracle"]  # the oracle plans only: no video model to score
    scores = {m: json.loads((score_dir / f"{m}.json").read_text()) for m in scored if (score_dir / f"{m}.json").is_file()}
    if scores:
        say(f"reusing the scores of {len(scores)} method(s) in {score_dir}")
    todo_scores = [m for m in scored if m not in scores]
    grid = miniature_cells(cfg, prior_path, todo_stages, cells, todo_scores, todo_domain)
    if grid:
        say(f"to do: {len(todo_domain)} own-domain datasets, {', '.join(todo_stages) or 'no stage'}, "
            f"{len(cells)} planning cells, {len(todo_scores)} score methods")
    names = [METHODS[m] for m in cfg.methods]

    def on_done(cell: Cell, result) -> dict:
        nonlocal rows, domain_text
        if cell.key[0] == "prior_domain":  # both datasets measured: kept, and the table printed
            own_domain[cell.key[1]] = result
            if len(own_domain) == len(DATASETS):
                measured = {name: own_domain[name] for name in DATASETS}
                save_errors(domain_dir, domain_keys, measured)
                domain_text = domain_report(cfg.prior_domain, prior, measured)
                log(domain_text)
        elif cell.key[0] in stages:
            stages[cell.key[0]].mark(True)
        elif cell.key[0] == "plan":  # rows in the table's order (methods, then tasks), whichever cell ends first
            rows = grid_order(merge_rows(rows, result), names, cfg.tasks)
            write_rows(results, rows)
            return {"succeeded": f"{sum(r['success'] for r in result)}/{len(result)}"}
        else:  # ("scores", mode)
            scores[cell.key[1]] = result
            atomic_write_text(score_dir / f"{cell.key[1]}.json", json.dumps(result))
        return {}

    try:
        run_grid(grid, cfg.ray, on_done, tag="quickstart", log=log)
    finally:
        release_cell_runner()  # the cells' models, where they ran in this process
    plan = aggregate(rows)
    write_tables(plan, pc.out_dir, lambda m: None if "\n" in m else say(m))
    scores = {METHODS[m]: scores[m] for m in scored}
    scores.update(reference_errors(cfg, prior.codec, Demos(out / "demos"), indomain_config(cfg, out).model.frames + 1))
    ev.mark(True)
    text = "\n\n".join(part for part in [
        domain_text,
        "## Visual planning (closed loop)\n\n" + markdown(plan),
        paired_report(rows, cfg.seen_tasks, cfg.unseen_tasks, base=METHODS["indomain"],
                      methods=(METHODS["ipa"], METHODS["pa"]), claim=METHODS["ipa"]),
        unseen_rule(plan, cfg) if {"oracle", "indomain"} <= set(cfg.methods) else "",
        "## Policy discrimination: TADPoLe margin, expert − suboptimal (mean per-step reward; > 0 ranks the "
        "expert first)\n\n" + score_table(scores, cfg, "margin", "margin w/", "+.3f") if scored else "",
        f"## Continued denoising: pixel MSE to the real frames (noise level {cfg.scores.continued.noise_level}, "
        f"{cfg.scores.continued.num_steps} DDIM steps; lower is better)\n\n"
        + score_table(scores, cfg, "continued_mse", "MSE w/", ".4f"),
        f"(* = seen task; mean ± sample std over seeds; device: {jax.devices()[0].device_kind})"] if part)
    (out / "table.md").write_text(text + "\n")
    log(text)
    say(f"reused: {', '.join(reused) if reused else 'nothing (cold run)'}; done in {time.perf_counter() - t0:.0f}s; "
        f"table: {out / 'table.md'}; GIFs (frame | plan) and PNG strips: {out / 'eval' / 'plan' / 'gifs'}")
    return {"plan": plan, "scores": scores, "markdown": text, "reused": reused}
