"""The miniature benchmark (``a2a quickstart``) end to end at a tiny size: one seen and one
unseen task, 32 px frames, an untrained tiny prior (3 frames of 8x8x4 latents) and an in-domain
model of its shapes, seconds of training, the methods in-domain only, IPA and finetuned prior
(the prior in every composition mode: test_prior.py). Asserts the tables' shape, the GIFs and
strips, the continued-denoising references, that a rerun reuses every stage and says so, that a
killed evaluation resumes to the uninterrupted result, and that a stage made with other
settings is refused."""

import dataclasses
import json

import numpy as np
import pytest

from a2a_jax.config import load_config
from a2a_jax.errors import UserError
from a2a_jax.eval import miniature
from a2a_jax.eval.miniature import METHODS, MiniatureConfig, run_miniature
from a2a_jax.eval.prior_domain import PriorDomainConfig
from a2a_jax.grid import GridConfig
from a2a_jax.train.indomain import IndomainTrainConfig
from a2a_jax.train.prior import PriorConfig, init_prior, save_prior
from ports.render import RenderConfig

INDOMAIN = load_config(IndomainTrainConfig, "indomain_tiny", ["model.latent_size=8"])  # 3 frames, 8x8 latents
PRIOR = PriorConfig(model=dataclasses.replace(INDOMAIN.model, cross_attention=True),
                    frame_size=32, codec_factor=4, text_len=4)


def tiny_config(out_dir, prior, indomain="indomain_tiny") -> MiniatureConfig:
    return MiniatureConfig(
        seen_tasks=("door-close",), unseen_tasks=("drawer-close",), prior=str(prior), indomain=str(indomain),
        render=RenderConfig(height=32, width=32, fast=True),
        demos=miniature.DemoConfig(expert_episodes=2, suboptimal_episodes=2, max_steps=100, batch_size=4),  # experts succeed by ~80
        indomain_steps=4, indomain_clips=8, idm_epochs=1, finetune_steps=2, methods=("indomain", "ipa", "finetune"),
        planning=miniature.PlanningConfig(seeds=(0,), rollouts=4, max_steps=3, actions_per_plan=2, ddim_steps=2),  # 4 envs
        scores=miniature.ScoresConfig(seeds=(0, 1), episodes=1, clips=2,
                                      continued=miniature.ContinuedConfig(num_steps=2)),
        prior_domain=PriorDomainConfig(tasks=("door-close",), episodes=1, clips=2, num_steps=2),
        ray=GridConfig(workers=2), out_dir=str(out_dir))  # two Ray workers, as on a 2-core CPU


@pytest.fixture(scope="module")
def first_run(tmp_path_factory):
    root = tmp_path_factory.mktemp("mini")
    prior = save_prior(init_prior(PRIOR), root / "prior")
    (root / "indomain.yaml").write_text("base: indomain_tiny\nmodel: {latent_size: 8}\n")
    cfg = tiny_config(root / "out", prior, root / "indomain.yaml")
    return cfg, run_miniature(cfg)


def test_first_run_writes_every_table_cell_and_the_gifs(first_run):
    cfg, result = first_run
    assert result["reused"] == []
    plan = result["plan"]
    assert plan["methods"] == [METHODS[m] for m in cfg.methods] and plan["tasks"] == list(cfg.tasks)
    for name in plan["methods"]:
        for task in cfg.tasks:
            cell = plan["cells"][name][task]
            assert cell["seeds"] == 1 and cell["rollouts"] == 4 and 0.0 <= cell["mean"] <= 100.0
            assert cell["seen"] == (task in cfg.seen_tasks)
            gif = miniature.pathlib.Path(cfg.out_dir) / "eval" / "plan" / "gifs" / name / f"{task}.gif"
            assert gif.is_file() and gif.with_suffix(".png").is_file()
    assert set(result["scores"]) == {*plan["methods"], "Codec round trip", "No motion (frame 0 held)"}
    for per_task in (result["scores"][m] for m in plan["methods"]):
        assert set(per_task) == set(cfg.tasks)
        for cell in per_task.values():
            assert set(cell["margin"]) == set(cell["continued_mse"]) == {"0", "1"}
            assert all(np.isfinite(v) for v in cell["margin"].values())
            assert all(0.0 < v < 1.0 for v in cell["continued_mse"].values())
    floor, still = result["scores"]["Codec round trip"], result["scores"]["No motion (frame 0 held)"]
    for task in cfg.tasks:  # the codec's error is below holding the first frame (the clips move)
        assert 0.0 < floor[task]["continued_mse"]["0"] < still[task]["continued_mse"]["0"]
    md = result["markdown"]
    for title in ("The prior in its own domain", "Visual planning", "Paired differences", "Policy discrimination",
                  "Continued denoising"):
        assert title in md
    verdicts = [line for line in md.splitlines() if line.startswith("verdict: ")]
    assert len(verdicts) == 1 and "on the unseen tasks" in verdicts[0] and "4 paired rollouts" in verdicts[0]
    assert md.index("The prior in its own domain") < md.index("Visual planning")  # printed first
    assert "prior acceptance: FAIL" in md  # an untrained prior fails it
    assert (miniature.pathlib.Path(cfg.out_dir) / "table.md").read_text().strip() == md.strip()


def test_rerun_reuses_every_stage_and_says_so(first_run, capsys):
    cfg, result = first_run
    again = run_miniature(cfg)
    assert again["reused"] == ["demos", "in-domain model", "inverse dynamics model", "finetuned prior", "evaluation"]
    out = capsys.readouterr().out
    assert "reusing in-domain model" in out and "keeping 6 finished (method, task) cells" in out
    assert again["markdown"] == result["markdown"]


def test_killed_evaluation_resumes_to_the_uninterrupted_result(first_run):
    cfg, result = first_run
    out = miniature.pathlib.Path(cfg.out_dir)
    rows_file = out / "eval" / "plan" / "results.jsonl"
    rows = [json.loads(line) for line in rows_file.read_text().splitlines()]
    last = METHODS[cfg.methods[-1]]
    rows_file.write_text("".join(json.dumps(r) + "\n" for r in rows if r["method"] != last))  # killed mid-method
    (out / "eval" / "scores" / f"{cfg.methods[-1]}.json").unlink()
    resumed = run_miniature(cfg)
    assert resumed["markdown"] == result["markdown"]
    assert resumed["scores"] == result["scores"]


def test_stage_made_with_other_settings_is_refused_naming_it(first_run):
    cfg, _ = first_run
    with pytest.raises(UserError, match=r"indomain was made with other settings \(changed: \['config.steps'\]\)"):
        run_miniature(dataclasses.replace(cfg, indomain_steps=cfg.indomain_steps + 1))


def test_only_the_stages_the_methods_read_are_built(tmp_path):
    cfg = tiny_config(tmp_path, tmp_path / "prior")
    assert miniature.needed_stages(cfg) == ("demos", "indomain", "idm", "prior_finetuned")
    assert miniature.needed_stages(dataclasses.replace(cfg, methods=("oracle",))) == ("demos", "idm")
    assert miniature.needed_stages(dataclasses.replace(cfg, methods=("vanilla", "pa"))) == ("demos", "indomain", "idm")


def test_bad_values_are_refused_before_any_work(tmp_path):
    cfg = tiny_config(tmp_path / "out", tmp_path / "no_prior")
    with pytest.raises(UserError, match="wrong side"):
        run_miniature(dataclasses.replace(cfg, unseen_tasks=("door-close",), seen_tasks=("reach",)))
    with pytest.raises(UserError, match="methods: unknown"):
        run_miniature(dataclasses.replace(cfg, methods=("ipa", "dreamy")))
    with pytest.raises(UserError, match=r"actions_per_plan=4 exceeds the 3 frames .* set planning.actions_per_plan<=3"):
        run_miniature(dataclasses.replace(cfg, planning=dataclasses.replace(cfg.planning, actions_per_plan=4)))
    with pytest.raises(UserError, match="no_prior"):
        run_miniature(cfg)
    assert not (tmp_path / "out").exists()


def test_an_indomain_model_of_another_latent_size_is_refused(first_run):
    cfg, _ = first_run
    with pytest.raises(UserError, match=r"plans 16x16 latents, the prior .* 8x8; pass indomain= a config with model.latent_size: 8"):
        run_miniature(dataclasses.replace(cfg, indomain="indomain_miniature"))
