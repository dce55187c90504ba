"""The stand-in prior in its own domain: is it a good video model of the tasks where it was
trained, before anything is composed with it? (``a2a quickstart`` prints this first;
``bench/prior_quality.py`` runs it alone.)

Two held-out datasets of the paper's 14 tasks (``a2a collect`` of the prior's corpus config
``corpus`` with another ``seed``, ``episodes`` expert episodes per task):

* **own views**: the corpus' own cameras and looks (for a corpus with per-episode views, new
  draws of the same distribution);
* **held-out view**: one camera pose the corpus was not rendered from (``heldout_view``, a
  fixed free camera of :mod:`ports.corpus_views`, look ``web``).

On ``clips`` real clips (1 + 8 frames) per task and dataset, the pixel MSE (0-1 scale) to the
real frames 1..8 of:

* **prior**: the clip's latents noised to ``noise_level`` and denoised in ``num_steps`` DDIM
  steps by the prior (its caption, guidance ``guidance``, conditioned on frame 0);
* **wrong caption**: the same with the next task's caption (in ``tasks``, then the 14; what its text adds);
* **no motion**: frame 0 through the codec, held for every frame;
* **codec floor**: the clip through the codec (what any model's frames can reach).

Beside them, the motion in the clips (:func:`motion`: mean |frame_i − frame_0|, 0-1 scale) of the
real clips through the codec and of the prior's denoised ones: a prior whose clips barely move
scores close to no motion without modelling the task.

Acceptance rule of a shipped prior (:func:`acceptance`): in each dataset, the prior's error is
below no motion's on every task, and its mean below its wrong-caption self's.
"""

from __future__ import annotations

import dataclasses
import json
import pathlib
from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np

from a2a_jax.config import ConfigError, load_config, setting, to_dict
from a2a_jax.run_folder import atomic_write_text
from a2a_jax.tables import markdown_table
from ports.corpus_views import ViewsConfig

COLUMNS = ("prior", "wrong caption", "no motion", "codec floor")
MOTION = ("real motion", "prior motion")
DATASETS = ("own views", "held-out view")  # the two held-out datasets (heldout_configs)
HELDOUT_VIEW = ViewsConfig(looks=("web",), random_poses=1.0, lookat_jitter=0.0, azimuth=(200.0, 200.0),
                           elevation=(-25.0, -25.0), distance=(1.0, 1.0))


@dataclasses.dataclass(frozen=True)
class PriorDomainConfig:
    corpus: str = "collect_corpus_web"  # the collect config (name or path) of the prior's training corpus (the shipped one's)
    tasks: tuple[str, ...] = ()  # () = the paper's 14 MetaWorld tasks (prior_tasks())
    seed: int = 1  # held-out episodes: another collection seed than the corpus'
    episodes: int = setting(3, min=1)  # expert episodes per task and dataset
    clips: int = setting(8, min=1)  # real clips per task and dataset
    noise_level: int = setting(700, min=1, max=999)  # the real clips are noised to this level, then denoised
    num_steps: int = setting(10, min=1)  # DDIM steps of the continued denoising
    guidance: float = 2.5  # classifier-free guidance weight of the denoising
    heldout_view: ViewsConfig = HELDOUT_VIEW  # the camera pose (and look) the corpus was not rendered from


def prior_tasks() -> tuple[str, ...]:
    """The paper's 14 MetaWorld tasks, seen ones first."""
    from a2a_jax.prompts import prompt_table

    table = [p for p in prompt_table().values() if p.domain == "metaworld"]
    return tuple(p.task for p in table if p.seen) + tuple(p.task for p in table if not p.seen)


def domain_tasks(cfg: PriorDomainConfig) -> tuple[str, ...]:
    return cfg.tasks or prior_tasks()


def heldout_configs(cfg: PriorDomainConfig, out: pathlib.Path, frame_size: int) -> dict[str, object]:
    """``{"own views": CollectConfig, "held-out view": CollectConfig}`` of the two held-out datasets
    under ``out``, at the prior's ``frame_size``."""
    from a2a_jax.data.collect import CollectConfig, PolicySpec

    base = load_config(CollectConfig, cfg.corpus)
    if base.source != "reference":
        raise ConfigError(f"prior_domain.corpus={cfg.corpus!r} is not a corpus config (source: reference)")
    if base.seed == cfg.seed:
        raise ConfigError(f"prior_domain.seed={cfg.seed} is the corpus' own seed; held-out episodes need another")
    own = dataclasses.replace(base, out=str(out / "own_views"), tasks=domain_tasks(cfg), seed=cfg.seed,
                              policies=(PolicySpec("expert", 1.0, cfg.episodes),), batch_size=cfg.episodes,
                              render=dataclasses.replace(base.render, height=frame_size, width=frame_size))
    held = dataclasses.replace(own, out=str(out / "heldout_view"), views=cfg.heldout_view, render=dataclasses.replace(
        own.render, camera="", camera_pos=None, web_look=False))
    return dict(zip(DATASETS, (own, held)))


def domain_errors(prior, root: str | pathlib.Path, cfg: PriorDomainConfig) -> dict[str, dict[str, float]]:
    """``{task: {column: pixel MSE}}`` (:data:`COLUMNS`, and the :data:`MOTION` columns) on ``cfg.clips``
    clips per task of the dataset at ``root``."""
    from a2a_jax.data.loaders import Demos, clip_frame_indices
    from a2a_jax.diffusion.sampling import continued_denoising
    from a2a_jax.prompts import corpus_captions
    from a2a_jax.video import pixel_mse

    score, codec = prior.score_model, prior.codec

    def guided(x, t, cond):
        c, u = score.pair_fn(x, t, cond)
        return u + cfg.guidance * (c - u)

    @jax.jit
    def denoise(x0, cond, key):
        return continued_denoising(guided, score.schedule, x0, cond, key=key, noise_level=cfg.noise_level,
                                   num_steps=cfg.num_steps)[0]

    tasks = domain_tasks(cfg)
    eps = Demos(root).episodes(tasks)
    captions = corpus_captions()
    order = list(dict.fromkeys(tasks + prior_tasks()))
    wrong = {t: order[(order.index(t) + 1) % len(order)] for t in tasks}  # the next task's caption
    out = {}
    for i, task in enumerate(tasks):
        frames, length = eps.frames[eps.task == task], eps.length[eps.task == task]
        rng = np.random.default_rng(i)
        ep = rng.integers(0, len(length), cfg.clips)
        real = frames[ep[:, None], clip_frame_indices(rng, length[ep], 1 + prior.config.model.frames)]
        z = codec.encode(jnp.asarray(real))
        decoded = np.asarray(codec.decode(z))
        key = jax.random.key(i)
        with_frame0 = lambda pred: np.concatenate([decoded[:, :1], np.asarray(codec.decode(pred))], 1)
        videos = {"prior": with_frame0(denoise(z[:, 1:], prior.cond([captions[task]] * cfg.clips, z[:, 0]), key)),
                  "wrong caption": with_frame0(denoise(z[:, 1:], prior.cond([captions[wrong[task]]] * cfg.clips, z[:, 0]), key)),
                  "no motion": np.repeat(decoded[:, :1], real.shape[1], axis=1), "codec floor": decoded}
        out[task] = {name: pixel_mse(video, real) for name, video in videos.items()}
        out[task].update({"real motion": motion(decoded), "prior motion": motion(videos["prior"])})
    return out


def motion(video: np.ndarray) -> float:
    """Mean |frame_i − frame_0| over frames 1.. of uint8 ``video`` (B, F, H, W, 3), 0-1 scale."""
    v = np.asarray(video, np.float32) / 255.0
    return float(np.abs(v[:, 1:] - v[:, :1]).mean())


def acceptance(results: dict[str, dict[str, dict[str, float]]]) -> tuple[bool, str]:
    """(passed, verdict line) of the rule in the module doc over ``{dataset: domain_errors}``."""
    parts, passed = [], True
    for name, errors in results.items():
        worse = [t for t, e in errors.items() if not e["prior"] < e["no motion"]]
        prior, wrong = (float(np.mean([e[k] for e in errors.values()])) for k in ("prior", "wrong caption"))
        ok = not worse and prior < wrong
        passed &= ok
        parts.append(f"{name}: beats no motion on {len(errors) - len(worse)}/{len(errors)} tasks"
                     + (f" (not on {', '.join(worse)})" if worse else "")
                     + f", mean {prior:.4f} vs {wrong:.4f} with a wrong caption ({'better' if prior < wrong else 'not better'})")
    return passed, f"prior acceptance: {'PASS' if passed else 'FAIL'} — " + "; ".join(parts)


def domain_tables(results: dict[str, dict[str, dict[str, float]]], seen: tuple[str, ...]) -> str:
    """One markdown table per dataset: tasks x (:data:`COLUMNS`, :data:`MOTION`) + seen / unseen means."""
    blocks = []
    for name, errors in results.items():
        rows = [("task", "split", *COLUMNS, *MOTION)]
        split = {t: "seen" if t in seen else "unseen" for t in errors}
        rows += [(t, split[t], *(f"{e[c]:.4f}" for c in COLUMNS + MOTION)) for t, e in errors.items()]
        for s in ("seen", "unseen"):
            group = [e for t, e in errors.items() if split[t] == s]
            if group:
                rows.append((f"mean ({len(group)} tasks)", s,
                             *(f"{np.mean([e[c] for e in group]):.4f}" for c in COLUMNS + MOTION)))
        blocks.append(f"### {name}\n\n" + markdown_table(rows))
    return "\n\n".join(blocks)


def domain_settings(cfg: PriorDomainConfig, prior_path: str) -> dict:
    """What the measured errors depend on: the config, the prior's weights (sha256), the columns."""
    from a2a_jax.train.prior import prior_digest

    return json.loads(json.dumps({"config": to_dict(cfg), "prior": prior_digest(prior_path), "columns": COLUMNS + MOTION}))


def saved_errors(out: pathlib.Path, settings: dict) -> dict | None:
    """The results kept in ``out/errors.json`` when measured with ``settings``, else None."""
    cache = out / "errors.json"
    saved = json.loads(cache.read_text()) if cache.is_file() else {}
    return saved["results"] if saved.get("settings") == settings else None


def save_errors(out: pathlib.Path, settings: dict, results: dict) -> None:
    atomic_write_text(out / "errors.json", json.dumps({"settings": settings, "results": results}, indent=1))


def measure_dataset(cfg: PriorDomainConfig, prior, name: str, out: pathlib.Path,
                    log: Callable[[str], None] = print) -> dict[str, dict[str, float]]:
    """Collects (or resumes) the held-out dataset ``name`` (of :func:`heldout_configs`) under ``out``
    and returns :func:`domain_errors` on it."""
    from a2a_jax.data.collect import collect

    collect_cfg = heldout_configs(cfg, out, prior.config.frame_size)[name]
    collect(collect_cfg, log=log)
    errors = domain_errors(prior, collect_cfg.out, cfg)
    log(f"[prior domain] {name}: measured on {collect_cfg.out}")
    return errors


def domain_report(cfg: PriorDomainConfig, prior, results: dict[str, dict[str, dict[str, float]]]) -> str:
    """The markdown: the section title, one table per dataset, the verdict line."""
    from a2a_jax.prompts import seen_tasks

    _, verdict = acceptance(results)
    return (f"## The prior in its own domain: continued-denoising pixel MSE to the real frames on held-out corpus "
            f"episodes (seed {cfg.seed}, {cfg.clips} clips per task; noise level {cfg.noise_level}, {cfg.num_steps} "
            f"DDIM steps, guidance {cfg.guidance}; lower is better; prior step {prior.step})\n\n"
            + domain_tables(results, seen_tasks()) + "\n\n" + verdict)



def prior_domain_report(cfg: PriorDomainConfig, prior_path: str, prior, out: pathlib.Path,
                        log: Callable[[str], None] = print) -> str:
    """Both held-out datasets measured in turn (kept in ``out/errors.json`` while the prior and
    ``cfg`` are the same), as :func:`domain_report`'s markdown. (The quickstart runs the two
    datasets as cells of its grid.)"""
    settings = domain_settings(cfg, prior_path)
    results = saved_errors(out, settings)
    if results is not None:
        log(f"[prior domain] reusing {out / 'errors.json'}")
    else:
        results = {name: measure_dataset(cfg, prior, name, out, log) for name in DATASETS}
        save_errors(out, settings, results)
    return domain_report(cfg, prior, results)
