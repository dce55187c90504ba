"""Every task the project knows, with its prompts (``a2a tasks``)."""

from __future__ import annotations

from a2a_jax.prompts import prompt_table


def cli_tasks(overrides: list[str]) -> int:
    if overrides:
        from a2a_jax.config import ConfigError

        raise ConfigError(f"`a2a tasks` takes no options, got {overrides}")
    from a2a_jax.envs.metaworld.tasks import task_names

    ported = set(task_names())
    rows = [("task", "domain", "seen", "eval", "in-domain prompt", "AnimateDiff prompt", "DreamBooth")]
    for p in prompt_table().values():
        status = "" if p.domain != "metaworld" or p.task in ported else " (not ported)"
        rows.append((p.task + status, p.domain, "*" if p.seen else "", "*" if p.eval else "",
                     p.in_domain, p.animatediff, p.identifier))
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    for r in rows:
        print("  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip())
    return 0
