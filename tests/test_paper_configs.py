"""configs/paper/: every table's config loads into its verb's dataclass (unknown keys refused at load
time), names its large model through the stacks, checks its checkpoints before any work, and, from
a folder laid out as the public repositories (tiny models), takes a step through its own verb."""

import pytest

from a2a_jax.config import CONFIG_DIR, load_config
from a2a_jax.pretrained import ANIMATEDIFF, ANIMATELCM, AnimateDiffConfig, resolve_large

VERB = {"planning": ("a2a_jax.eval.plan_success", "EvalPlanConfig"), "supervision": ("a2a_jax.rl.supervise", "SuperviseConfig"),
        "fvd": ("a2a_jax.eval.video_quality", "FvdConfig"), "discrimination": ("a2a_jax.rewards.discriminate",
                                                                               "DiscriminateConfig")}
TABLES = sorted(p.stem for p in (CONFIG_DIR / "paper").glob("*.yaml"))


def _config(table):
    import importlib

    module, cls = VERB[table.split("_")[0]]
    return load_config(getattr(importlib.import_module(module), cls), f"paper/{table}")


@pytest.mark.parametrize("table", TABLES)
def test_paper_config_loads_and_names_the_papers_stack(table):
    cfg = _config(table)
    lcm = "animatelcm" in table
    if hasattr(cfg, "methods"):
        for m in cfg.methods:
            large = resolve_large(m.large)
            assert isinstance(large, AnimateDiffConfig)
            assert (large.base, large.scheduler) == ((ANIMATELCM if lcm else ANIMATEDIFF).base, "lcm" if lcm else "ddim")
        assert getattr(cfg, "action_repeat", 2) == 2 and cfg.sampler.kind == ("lcm" if lcm else "ddim")
    else:
        large = cfg.reward.large
        assert large.base == (ANIMATELCM if lcm else ANIMATEDIFF).base and large.scheduler == ("lcm" if lcm else "ddim")


def test_every_planning_table_refuses_missing_checkpoints_before_env_work(tmp_path, monkeypatch):
    import a2a_jax.eval.plan_success as plan

    monkeypatch.chdir(tmp_path)  # no checkpoints/ here
    for table in [t for t in TABLES if t.startswith("planning")]:
        with pytest.raises(FileNotFoundError) as err:
            plan.validate(_config(table))
        msg = str(err.value)
        assert "nothing was run" in msg and "base checkpoints/" in msg and "runs/idm" in msg


def test_finetuned_and_dreambooth_overrides_sit_on_the_animatediff_stack():
    ft, db = resolve_large("paper/large/finetuned"), resolve_large("paper/large/dreambooth")
    assert ft.motion_adapter == "runs/finetune/motion_adapter" and ft.controlnet == ANIMATEDIFF.controlnet
    assert db.dreambooth == "runs/dreambooth/lora" and db.motion_lora == ANIMATEDIFF.motion_lora


def test_fvd_demos_config_collects_the_14_fvd_tasks_long_enough_for_16_frames():
    from a2a_jax.data.collect import CollectConfig
    from a2a_jax.eval.video_quality import SEEN, UNSEEN, kind_frames

    demos = load_config(CollectConfig, "collect_fvd")
    assert sorted(demos.tasks) == sorted(SEEN + UNSEEN) and len(demos.tasks) == 14
    for table in ("fvd_freeform", "fvd_continued"):
        cfg = _config(table)
        assert cfg.demos == demos.out and (cfg.seen_tasks, cfg.unseen_tasks) == (SEEN, UNSEEN)
        assert max(kind_frames(cfg).values()) <= demos.max_steps  # episodes: up to max_steps, the experts succeed at ~45-120
    assert kind_frames(_config("fvd_continued")) == {"continued": 16}
    assert kind_frames(_config("fvd_freeform")) == {"freeform": 9}


def test_every_table_config_has_the_papers_rows_and_tasks():
    """Config coverage: each table's methods are the paper's columns, on the paper's 9 tasks."""
    nine = ["door-close", "door-open", "window-close", "window-open", "drawer-close", "drawer-open", "coffee-push",
            "soccer", "button-press"]
    six = ["vanilla", "indomain", "finetune", "dreambooth", "pa", "ipa"]
    rows = {"planning_metaworld": six, "planning_suboptimal": ["indomain", "pa", "ipa"],
            "planning_animatelcm": ["vanilla", "indomain", "pa", "ipa"], "fvd_freeform": six, "fvd_continued": six}
    for table, modes in rows.items():
        cfg = _config(table)
        assert sorted(m.mode for m in cfg.methods) == sorted(modes), table
        if table.startswith("planning"):
            assert sorted(cfg.tasks) == sorted(nine) and (cfg.seeds, cfg.rollouts) == ((0, 1, 2, 3, 4), 3), table
    for table in ("supervision_metaworld_animatediff", "supervision_metaworld_animatelcm"):
        assert sorted(_config(table).tasks) == sorted(nine), table


@pytest.fixture(scope="module")
def public_layout(tmp_path_factory):
    """A working folder as a user has it after downloading the public checkpoints and training
    (``ports.public_layout``: tiny stand-ins in the published layouts and LoRA formats, the runs
    the paper configs name, two expert demos, an IDM, the rewards' text embeddings)."""
    pytest.importorskip("diffusers")
    pytest.importorskip("peft")
    pytest.importorskip("torch").set_num_threads(1)
    from ports.public_layout import build_public_layout

    return build_public_layout(tmp_path_factory.mktemp("work"))


@pytest.mark.parametrize("table", TABLES)
def test_paper_config_loads_its_models_from_the_public_layout(table, public_layout, monkeypatch):
    """Every table's config, run from a folder laid out as documented, finds and loads each of its
    methods' models through the verbs' own loaders, as configured (64² latents: a step of each is
    taken at 8² by test_paper_table_takes_a_step_from_the_public_layout)."""
    import dataclasses

    monkeypatch.chdir(public_layout)
    cfg = _config(table)
    if not hasattr(cfg, "methods"):  # supervision / discrimination: the reward's large model (vanilla mode)
        from a2a_jax.composition import CompositionConfig
        from a2a_jax.rewards.source import reward_source_from_config

        reward = dataclasses.replace(cfg.reward, composition=CompositionConfig("vanilla"))
        task = cfg.tasks[0] if hasattr(cfg, "tasks") else cfg.task
        source = reward_source_from_config(reward, task)
        assert source.model.frames is None  # vanilla: the large model alone
        return
    from a2a_jax.eval.plan_success import EvalPlanConfig, load_method
    from a2a_jax.eval.video_quality import kind_frames

    lengths = list(kind_frames(cfg).values()) if table.startswith("fvd") else [None]  # None: the models' own
    for m in cfg.methods:
        comp = m.composition()
        for n in lengths:
            plan_cfg = cfg if table.startswith("planning") else EvalPlanConfig(methods=(m,), codec=cfg.codec)
            models = load_method(plan_cfg, m, frames=None if n is None else n - 1)
            P = 8 if n is None else n - 1
            assert "codec" in models and ("small" in models) == comp.uses_small, (table, m.name)
            if comp.uses_large:
                large = models["large"]
                assert large.leading_frames == 1 and large.score.num_frames == P + 1, (table, m.name)  # SparseCtrl frame
            if comp.uses_small:
                assert models["small"].score.num_frames == P, (table, m.name)


# --------------------------------------------------------------------- a step of every table


@pytest.mark.parametrize("table", TABLES)
def test_paper_table_takes_a_step_from_the_public_layout(table, public_layout, tmp_path, monkeypatch):
    """Every table's config through its own verb (the CLI, in process) from the public layout, made
    small by overrides only (``ports.public_layout.table_overrides``: the stacks at 8x8 latents in
    float32, 64 px frames, one seed / rollout, 2 sampler steps; TD-MPC one round of 8 agent steps
    and one update; FVD 2 videos per set): each of its methods (supervision / discrimination: the
    table's mode, IPA) takes a step and the verb writes the table's outputs."""
    import json

    import imageio.v2 as imageio
    import numpy as np

    from a2a_jax import cli
    from ports.public_layout import VERBS, table_overrides

    monkeypatch.chdir(public_layout)
    cfg = _config(table)
    family, out = table.split("_")[0], tmp_path / "out"
    task = [f"tasks=[{cfg.tasks[0]}]"] if hasattr(cfg, "tasks") else []
    where = f"out={out / 'grid.md'}" if family == "discrimination" else f"out_dir={out}"
    assert cli.run([VERBS[family], f"config=paper/{table}", *table_overrides(family, "tiny"), *task, where]) == 0
    names = [m.name for m in getattr(cfg, "methods", ())]
    if family == "planning":
        rows = [json.loads(line) for line in (out / "results.jsonl").read_text().splitlines()]
        assert sorted(r["method"] for r in rows) == sorted(names) and json.loads((out / "table.json").read_text())["methods"] == names
        assert all(r["task"] == cfg.tasks[0] and isinstance(r["success"], bool) for r in rows)
        for name in names:  # 2 frames: the first and the one reached; each the frame then its 8-frame plan
            gif = np.stack(imageio.mimread(out / "gifs" / name / f"{cfg.tasks[0]}.gif"))
            assert gif.shape == (2, 64, 9 * 64, 3) and gif[0, :, 64:].std() > 0, name
    elif family == "supervision":
        run = out / cfg.tasks[0] / cfg.reward.composition.mode / "seed_1"
        (row,) = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()]
        assert row["step"] == 8 and "total_loss" in row and all(np.isfinite(v) for v in row.values())  # one update
        assert row["episode_reward"] != row["episode_gt_reward"]  # the TADPoLe reward entered the buffer
        result = json.loads((run / "result.json").read_text())
        assert result["step"] == 8 and np.isfinite(result["return"]) and (run / "rollout_8.gif").stat().st_size > 0
    elif family == "fvd":
        (kind,) = cfg.kinds
        scores = json.loads((out / "fvd.json").read_text())["fvd"][kind]
        assert sorted(scores) == sorted(names)
        assert all(sorted(c) == ["seen", "unseen"] and np.isfinite(list(c.values())).all() for c in scores.values())
        if kind == "continued":  # rows: noised input, result, ground truth of 16-frame clips
            assert imageio.imread(out / "strips" / f"{names[0]}_seen.png").shape == (3 * 64, 16 * 64, 3)
    else:
        lines = (out / "grid.md").read_text().splitlines()
        assert lines[0] == f"# Policy discrimination: {cfg.task}, {cfg.reward.composition.mode}"
        (cells,) = [line.split("|")[1:-1] for line in lines[4:]]  # one setting: context 8, stride 4, noise 700
        assert [c.strip() for c in cells[:3]] == ["8", "4", "700"] and all(np.isfinite(float(c)) for c in cells[3:6])
