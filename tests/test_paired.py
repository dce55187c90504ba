"""Paired method comparisons and the miniature's verdict (a2a_jax.eval.paired)."""

from __future__ import annotations

import numpy as np
import pytest

from a2a_jax.eval.paired import paired_difference, paired_report, pairs, select_unseen_tasks, verdict
from a2a_jax.eval.plan_tables import aggregate


def rows_of(method: str, task: str, successes, seen=False) -> list[dict]:
    return [{"method": method, "task": task, "seen": seen, "seed": i // 2, "rollout": i % 2, "success": bool(s),
             "steps": 5 if s else 0} for i, s in enumerate(successes)]


def test_pairs_match_task_seed_and_rollout_and_drop_unmatched():
    rows = rows_of("A", "t", [1, 0, 1]) + rows_of("B", "t", [0, 0]) + rows_of("A", "u", [1])
    a, b = pairs(rows, "A", "B", ("t",))
    np.testing.assert_array_equal(a, [True, False])
    np.testing.assert_array_equal(b, [False, False])


def test_paired_difference_interval_and_mcnemar():
    a = np.array([1, 1, 1, 1, 0, 0, 1, 0] * 5, bool)
    b = np.array([0, 0, 1, 1, 0, 0, 0, 1] * 5, bool)
    s = paired_difference(a, b)
    assert s["n"] == 40 and s["difference"] == pytest.approx(100 * (a.mean() - b.mean()))  # +25 points
    assert s["low"] < s["difference"] < s["high"] and s["low"] > 0
    assert s["p"] == pytest.approx(0.041389, abs=1e-6)  # 20 discordant pairs, 15 for a: 2 P(Bin(20, 1/2) >= 15)
    same = paired_difference(a, a)
    assert (same["difference"], same["low"], same["high"], same["p"]) == (0.0, 0.0, 0.0, 1.0)
    assert paired_difference(a, b) == s  # deterministic
    with pytest.raises(ValueError):
        paired_difference(a[:0], b[:0])


def test_verdict_reproduced_not_reproduced_undecided():
    win = paired_difference(np.ones(40, bool), np.zeros(40, bool))
    assert verdict(win) == "reproduced"
    flat = paired_difference(np.tile([True, False], 100), np.tile([True, False], 100))
    assert verdict(flat) == "not reproduced"  # no difference, and +10 points excluded
    few = paired_difference(np.array([1, 1, 0, 0], bool), np.array([0, 0, 0, 0], bool))
    assert verdict(few) == "undecided at this size"  # +50 points but 2 discordant pairs: p = 0.5
    worse = paired_difference(np.zeros(40, bool), np.ones(40, bool))
    assert verdict(worse) == "not reproduced"


def test_report_rows_and_verdict_line():
    ipa, ind = "Inverse Prob. Adaptation", "In-Domain-Only"
    rows = (rows_of(ind, "s", [1] * 8, True) + rows_of(ipa, "s", [1] * 8, True)
            + rows_of(ind, "u", [0] * 8) + rows_of(ipa, "u", [1] * 8))
    text = paired_report(rows, ("s",), ("u",))
    assert "| Inverse Prob. Adaptation | unseen | 8     | +100.0" in text
    assert "| Inverse Prob. Adaptation | all    | 16    | +50.0" in text
    assert "verdict: reproduced" in text and "p = 0.008" in text
    assert paired_report([r for r in rows if r["method"] == ind], ("s",), ("u",)) == ""  # nothing pairs with it


def test_unseen_tasks_rule_takes_oracle_solved_tasks_below_the_ceiling():
    rows = []
    for task, oracle, indomain in (("a", [1, 1, 1, 1], [1, 1, 1, 1]), ("b", [1, 1, 1, 0], [1, 0, 0, 0]),
                                   ("c", [1, 0, 0, 0], [0, 0, 0, 0]), ("d", [1, 1, 1, 1], [0, 0, 0, 0]),
                                   ("e", [1, 1, 1, 1], [1, 1, 0, 0])):
        rows += rows_of("Oracle", task, oracle) + rows_of("In-Domain-Only", task, indomain)
    pilot = aggregate(rows)
    assert select_unseen_tasks(pilot, "abcde", 5) == ("b", "d", "e")  # a: at the ceiling; c: the oracle fails
    assert select_unseen_tasks(pilot, "abcde", 2) == ("b", "d")
    assert select_unseen_tasks(pilot, "edcba", 2) == ("e", "d")


def test_the_quickstart_pilot_config_and_its_rule_line():
    """config=quickstart_pilot: every paper unseen task a candidate, rows oracle + in-domain only
    (the oracle waits for the IDM only); its rule line names the tasks that qualify."""
    import dataclasses

    from a2a_jax.config import load_config
    from a2a_jax.eval.miniature import METHODS, MiniatureConfig, method_needs, unseen_rule, validate

    cfg = load_config(MiniatureConfig, "quickstart_pilot")
    validate(cfg)
    assert cfg.methods == ("oracle", "indomain") and len(cfg.unseen_tasks) == 7
    assert method_needs(cfg, "oracle") == ("idm",) and "oracle" not in load_config(MiniatureConfig, "quickstart").methods
    rows = []
    for task, oracle, indomain in (("drawer-close", [1, 1, 1, 1], [1, 1, 1, 1]), ("soccer", [1, 1, 1, 0], [1, 0, 0, 0]),
                                   ("door-open", [0, 0, 0, 0], [0, 0, 0, 0])):
        rows += rows_of(METHODS["oracle"], task, oracle) + rows_of(METHODS["indomain"], task, indomain)
    small = dataclasses.replace(cfg, unseen_tasks=("drawer-close", "soccer", "door-open"))
    assert unseen_rule(aggregate(rows), small).endswith("of drawer-close, soccer, door-open, 1 qualify: soccer")
