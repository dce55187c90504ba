"""Every env the project knows, across suites: ``make_task_env(name)`` and ``a2a tasks``.

Names (parsed by :func:`a2a_jax.envs.names.parse_task`): ``pointmass``
(:mod:`a2a_jax.envs.pointmass`), ``dmc-<domain>-<task>`` (:mod:`a2a_jax.envs.dmc.env`), any other
name a MetaWorld task (``door-open`` or ``metaworld-door-open``). Every env has the API of
:class:`a2a_jax.envs.base.Env`; TD-MPC's action repeat is :func:`a2a_jax.envs.wrappers.action_repeat`.
"""

from __future__ import annotations

import dataclasses

from a2a_jax.envs.base import BackendConfig
from a2a_jax.envs.names import parse_task
from a2a_jax.prompts import prompt_table


def make_task_env(task: str, physics: BackendConfig = BackendConfig(), **overrides):
    """The batched env of ``task`` (cached: one per name and overrides), e.g.
    ``make_task_env("dmc-dog-walk")``, its physics on ``physics.backend`` (MetaWorld, DMC; the
    point mass is MJX only); ``overrides`` go to the suite's config."""
    name = parse_task(task)
    if name.suite == "pointmass":
        from a2a_jax.envs.pointmass import PointMassConfig, make_env

        return make_env(PointMassConfig(**overrides))
    if name.suite == "dmc":
        from a2a_jax.envs.dmc.env import DmcConfig, DmcPhysicsConfig, make_env

        config = DmcConfig(name.env, physics=DmcPhysicsConfig(**dataclasses.asdict(physics)), **overrides)
    else:
        from a2a_jax.envs.metaworld.env import MetaWorldConfig, PhysicsConfig, make_env

        config = MetaWorldConfig(name.task, physics=PhysicsConfig(**dataclasses.asdict(physics)), **overrides)
    return make_env(config)
def env_tasks() -> list[str]:
    """Every MetaWorld and DMC task an env can be made for."""
    from a2a_jax.envs.dmc import TASKS as DMC_TASKS
    from a2a_jax.envs.metaworld.tasks import task_names

    return list(task_names()) + list(DMC_TASKS)


def rl_tasks() -> list[str]:
    """The tasks ``a2a supervise`` trains on: every env task and the point mass."""
    return env_tasks() + ["pointmass"]


def task_table() -> str:
    """What ``a2a tasks`` prints: every task with its domain, split and prompts, and the DMC envs."""
    from a2a_jax.envs.dmc import TASKS as DMC_TASKS
    from a2a_jax.envs.metaworld.tasks import task_names

    ported = set(task_names())
    rows = [("task", "domain", "seen", "eval", "in-domain prompt", "AnimateDiff prompt", "DreamBooth")]
    for p in prompt_table().values():
        if p.domain == "metaworld":
            status = "" if p.task in ported else " (not ported)"
        else:  # DMC rows name a behaviour; the env is dmc-<task>, or the domain's walk env (no reward)
            status = f" (env dmc-{p.task})" if f"dmc-{p.task}" in DMC_TASKS else f" (novel: dmc-{p.task.split('-')[0]}-walk env, no reward)"
        rows.append((p.task + status, p.domain, "*" if p.seen else "", "*" if p.eval else "",
                     p.in_domain, p.animatediff, p.identifier))
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    lines = ["  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip() for r in rows]
    return "\n".join(lines + ["", f"DMC envs (a2a demo task=...): {', '.join(DMC_TASKS)}"])
