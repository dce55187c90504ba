"""Every ``a2a`` verb's entry, one function a verb: ``entry(cfg, overrides) -> exit code`` with its
config already loaded (:data:`a2a_jax.cli.VERBS` names the config class and its default YAML).
Each calls one library function and prints what the verb shows; the library is imported inside
the entry, so ``a2a tasks`` pays for no JAX compilation or torch import."""

from __future__ import annotations

import pathlib
from typing import Sequence


def tasks(cfg: None, overrides: Sequence[str]) -> int:
    from a2a_jax.envs.registry import task_table

    print(task_table())
    return 0


def demo(cfg, overrides: Sequence[str]) -> int:
    from a2a_jax.envs.demo import run_demo

    run_demo(cfg)
    return 0


def collect(cfg, overrides: Sequence[str]) -> int:
    from a2a_jax.data.collect import summary
    from a2a_jax.rl.agent import collect_demos

    print(summary(cfg, collect_demos(cfg)))
    return 0


def train_indomain(cfg, overrides: Sequence[str]) -> int:
    from a2a_jax.train.indomain import train

    train(cfg)
    return 0


def train_prior(cfg, overrides: Sequence[str]) -> int:
    from a2a_jax.train.prior import train_prior

    train_prior(cfg, overrides)  # the overrides: the command its README records
    return 0


def train_idm(cfg, overrides: Sequence[str]) -> int:
    from a2a_jax.planning.train_idm import train_idm

    train_idm(cfg)
    return 0


def finetune(cfg, overrides: Sequence[str]) -> int:
    from ports.adaptation import finetune

    finetune(cfg)
    return 0


def dreambooth(cfg, overrides: Sequence[str]) -> int:
    from ports.adaptation import dreambooth

    dreambooth(cfg)
    return 0


def eval_plan(cfg, overrides: Sequence[str]) -> int:
    from a2a_jax.eval.plan_success import evaluate

    evaluate(cfg)  # out_dir: locked by the dispatcher (VERBS' out key)
    return 0


def quickstart(cfg, overrides: Sequence[str]) -> int:
    from a2a_jax.eval.miniature import run_miniature

    run_miniature(cfg)  # out_dir: locked by the dispatcher (VERBS' out key)
    return 0


def supervise(cfg, overrides: Sequence[str]) -> int:
    from a2a_jax.eval.rl_tables import results_table
    from a2a_jax.rl.supervise import supervise

    print(results_table(supervise(cfg)))
    return 0


def discriminate(cfg, overrides: Sequence[str]) -> int:
    from a2a_jax.rewards.discriminate import discriminate
    from a2a_jax.run_folder import output_lock

    with output_lock(pathlib.Path(cfg.out).parent):  # the folder of the table it writes (out is a file: no VERBS out key)
        discriminate(cfg)
    return 0


def fvd(cfg, overrides: Sequence[str]) -> int:
    from a2a_jax.eval.video_quality import run_fvd

    run_fvd(cfg)  # out_dir: locked by the dispatcher (VERBS' out key)
    return 0


def weights(cfg, overrides: Sequence[str]) -> int:
    """Exit 0 when every listed table's checkpoints are present, 1 otherwise."""
    from a2a_jax.weights import report

    text, complete = report(cfg)
    print(text)
    return 0 if complete else 1
