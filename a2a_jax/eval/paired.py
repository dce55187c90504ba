"""Paired comparisons of planning methods and the miniature's verdict on the paper's claim.

``a2a eval-plan`` runs every method on the same initial states: rollout ``r`` of seed ``s`` of a
task starts from ``reset_key(s, task)`` for every method (:func:`a2a_jax.eval.plan_success.reset_seeds`).
So the rollouts of two methods pair up by (task, seed, rollout), and a difference of success
rates is measured on pairs:

* **difference**: success % of the method minus that of the baseline (in-domain only), over the
  pairs of a task set (the unseen tasks; all tasks);
* **95% interval**: the 2.5 / 97.5 percentiles of that difference over ``BOOTSTRAP`` resamples
  of the pairs with replacement (a fixed generator: the same rows give the same interval);
* **McNemar p**: the two-sided exact McNemar test of the pairs
  (:func:`paired_success_p`).

**Verdict** (:func:`verdict`), from IPA − in-domain only on the unseen tasks (the paper's claim:
adapting the internet prior with inverse probabilistic adaptation generalises to tasks the
in-domain demos did not show):

* *reproduced*: the interval lies above 0 and McNemar p < 0.05;
* *not reproduced*: the interval lies below ``MIN_EFFECT`` (+10 points): an improvement of
  that size is excluded (this includes IPA being significantly worse);
* *undecided at this size*: otherwise (the interval holds 0 and reaches ``MIN_EFFECT``): more
  rollouts or tasks are needed.

**Unseen tasks** of a size are chosen by :func:`select_unseen_tasks` from a pilot planning run of
the oracle (the scripted expert's frames through the IDM) and in-domain only on candidate tasks:
a task qualifies when the oracle solves it (success >= ``min_oracle``, default 75%: the IDM can
follow a good plan there) and in-domain only does not reach 100% (there is room to improve);
the first ``n`` qualifying tasks in the paper's table order are taken.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from a2a_jax.tables import markdown_table

BOOTSTRAP = 10_000
MIN_EFFECT = 10.0  # percentage points: the smallest improvement the verdict cares about


def paired_success_p(a: np.ndarray, b: np.ndarray) -> float:
    """Two-sided exact McNemar p of paired successes ``a``, ``b`` (bool (N,), episode i of both from
    the same initial state): of the pairs where exactly one succeeds, the count ``a`` wins is
    Binomial(n, 1/2) when neither is better. 1.0 without such pairs."""
    from scipy.stats import binomtest

    a, b = np.asarray(a, bool), np.asarray(b, bool)
    only_a, only_b = int((a & ~b).sum()), int((~a & b).sum())
    return 1.0 if only_a + only_b == 0 else float(binomtest(only_a, only_a + only_b, 0.5).pvalue)


def pairs(rows: Sequence[dict], method: str, base: str, tasks: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
    """(method successes, base successes), bool (N,), of the rollouts both ran on ``tasks``, paired
    by (task, seed, rollout)."""
    key = lambda r: (r["task"], int(r["seed"]), int(r["rollout"]))
    a = {key(r): bool(r["success"]) for r in rows if r["method"] == method and r["task"] in tasks}
    b = {key(r): bool(r["success"]) for r in rows if r["method"] == base and r["task"] in tasks}
    common = sorted(set(a) & set(b))
    return np.array([a[k] for k in common], bool), np.array([b[k] for k in common], bool)


def paired_difference(a: np.ndarray, b: np.ndarray, resamples: int = BOOTSTRAP, seed: int = 0) -> dict:
    """``{"n", "difference", "low", "high", "p"}``: success % of ``a`` minus ``b`` over paired
    rollouts, its 95% bootstrap interval and the exact McNemar p (module doc)."""
    if len(a) != len(b) or not len(a):
        raise ValueError(f"need paired, non-empty successes; got {len(a)} and {len(b)}")
    d = a.astype(float) - b.astype(float)
    idx = np.random.default_rng(seed).integers(0, len(d), (resamples, len(d)))
    boot = 100.0 * d[idx].mean(axis=1)
    low, high = np.percentile(boot, [2.5, 97.5])
    return {"n": int(len(d)), "difference": float(100.0 * d.mean()), "low": float(low), "high": float(high),
            "p": paired_success_p(a, b)}


def verdict(stat: dict, min_effect: float = MIN_EFFECT) -> str:
    """*reproduced*, *not reproduced* or *undecided at this size* (module doc) of one paired difference."""
    if stat["low"] > 0 and stat["p"] < 0.05:
        return "reproduced"
    if stat["high"] < min_effect:
        return "not reproduced"
    return "undecided at this size"


def paired_report(rows: Sequence[dict], seen: Sequence[str], unseen: Sequence[str],
                  base: str = "In-Domain-Only", methods: Sequence[str] = ("Inverse Prob. Adaptation", "Prob. Adaptation"),
                  claim: str = "Inverse Prob. Adaptation") -> str:
    """Markdown: each of ``methods`` present minus ``base`` on the unseen and on all tasks, then the
    verdict line from ``claim`` − ``base`` on the unseen tasks (none when either is missing); "" when no
    method pairs with ``base``."""
    present = {r["method"] for r in rows}
    table = [("method − " + base, "tasks", "pairs", "difference (points)", "95% interval", "McNemar p")]
    stats = {}
    for m in [m for m in methods if m in present and base in present]:
        for name, tasks in (("unseen", tuple(unseen)), ("all", tuple(seen) + tuple(unseen))):
            a, b = pairs(rows, m, base, tasks)
            if not len(a):
                continue
            s = stats[m, name] = paired_difference(a, b)
            table.append((m, name, str(s["n"]), f"{s['difference']:+.1f}", f"[{s['low']:+.1f}, {s['high']:+.1f}]",
                          f"{s['p']:.3f}"))
    if len(table) == 1:
        return ""
    text = ("## Paired differences (same initial states; 95% bootstrap interval over rollouts, exact McNemar p)\n\n"
            + markdown_table(table))
    if (claim, "unseen") in stats:
        s = stats[claim, "unseen"]
        text += (f"\n\nverdict: {verdict(s)} — {claim} − {base} on the unseen tasks: {s['difference']:+.1f} points "
                 f"[{s['low']:+.1f}, {s['high']:+.1f}], McNemar p = {s['p']:.3f}, {s['n']} paired rollouts "
                 f"(reproduced: interval above 0 and p < 0.05; not reproduced: interval below +{MIN_EFFECT:.0f})")
    return text


def select_unseen_tasks(pilot: dict, candidates: Sequence[str], n: int, oracle: str = "Oracle",
                        indomain: str = "In-Domain-Only", min_oracle: float = 75.0) -> tuple[str, ...]:
    """The first ``n`` of ``candidates`` where, in the pilot table ``pilot``
    (:func:`a2a_jax.eval.plan_tables.aggregate`), ``oracle`` succeeds >= ``min_oracle`` % and
    ``indomain`` < 100 % (module doc)."""
    cells = pilot["cells"]
    ok = [t for t in candidates
          if t in cells.get(oracle, {}) and t in cells.get(indomain, {})
          and cells[oracle][t]["mean"] >= min_oracle and cells[indomain][t]["mean"] < 100.0]
    return tuple(ok[:n])
