"""Config loading: numbers as a user writes them, declared limits, every shipped config loads."""

from __future__ import annotations

import dataclasses

import pytest

from a2a_jax import cli
from a2a_jax.config import ConfigError, config_names, from_dict, load_config, setting


@dataclasses.dataclass(frozen=True)
class Inner:
    rate: float = setting(0.5, min=0, max=1)  # a probability


@dataclasses.dataclass(frozen=True)
class Toy:
    lr: float = 1e-3  # a learning rate
    steps: int = setting(10, min=1)  # how long
    betas: tuple[float, ...] = (0.9, 0.99)  # two numbers
    limit: float | None = None  # optional
    mode: str = setting("a", choices=("a", "b"))  # a name
    names: tuple[str, ...] = setting(("x",), choices=lambda: ["x", "y"])  # names from a registry
    out: str = setting("v.gif", suffix=(".gif", ".mp4"))  # a video
    inner: Inner = Inner()


@pytest.mark.parametrize("text, value", [("1e-4", 1e-4), ("1E-3", 1e-3), (".5", 0.5), ("5.", 5.0), ("3", 3.0),
                                         ("-2.5e+2", -250.0), ("1.0e-4", 1e-4)])
def test_floats_parse_as_written(text, value):
    """PyYAML reads 1e-4 as a string; float fields take it as the number it is (overrides and lists)."""
    cfg = load_toy([f"lr={text}", f"betas=[{text}, {text}]", f"limit={text}"])
    assert cfg.lr == value and isinstance(cfg.lr, float)
    assert cfg.betas == (value, value) and cfg.limit == value


def test_floats_in_yaml_files(tmp_path):
    path = tmp_path / "toy.yaml"
    path.write_text("lr: 1e-4\nbetas: [1E-3, .5]\ninner: {rate: 5e-1}\n")
    cfg = load_config(Toy, path)
    assert (cfg.lr, cfg.betas, cfg.inner.rate) == (1e-4, (1e-3, 0.5), 0.5)


@pytest.mark.parametrize("override, names", [
    ("lr=abc", ["lr", "'abc'"]), ("lr=[1,2]", ["lr", "[1, 2]"]), ("lr=true", ["lr"]),
    ("steps=2.5", ["steps", "whole number"]), ("steps=0", ["steps", ">= 1"]), ("steps=1e9x", ["steps"]),
    ("inner.rate=1.5", ["inner.rate", "<= 1"]), ("inner.rate=-1e-3", ["inner.rate", ">= 0"]),
    ("mode=c", ["mode", "'c'", "a, b"]), ("names=[x, yy]", ["names", "'yy'", "did you mean 'y'"]),
    ("out=v.png", ["out", ".gif or .mp4"]), ("stpes=3", ["stpes", "did you mean 'steps'"]),
])
def test_bad_values_are_refused_by_name(override, names):
    with pytest.raises(ConfigError) as info:
        load_toy([override])
    for name in names:
        assert name in str(info.value), (name, str(info.value))


def test_whole_floats_are_ints():
    assert load_toy(["steps=1e3"]).steps == 1000


def load_toy(overrides):
    from a2a_jax.config import merge, parse_overrides

    return from_dict(Toy, merge({}, parse_overrides(overrides)))


def test_post_init_checks_become_config_errors():
    """A dataclass's own consistency check (__post_init__ ValueError) is refused as a ConfigError."""
    with pytest.raises(ConfigError, match="episode_length"):
        load_config(_load("supervise"), "tdmpc_metaworld", ["episode_length=3"])


def _load(verb):
    return cli._load(cli.VERBS[verb].config)


def test_every_shipped_config_loads_as_some_verb():
    """Every file under configs/ (recursively, configs/paper/ included) loads as one verb's config,
    or, for a method's large model (configs/paper/large/), as an AnimateDiffConfig."""
    from a2a_jax.pretrained import AnimateDiffConfig

    classes = {verb: _load(verb) for verb, v in cli.VERBS.items() if v.config} | {"large": AnimateDiffConfig}
    assert len(config_names()) >= 20
    for name in config_names():
        errors = []
        for cls in classes.values():
            try:
                load_config(cls, name)
                break
            except ConfigError as e:
                errors.append(str(e))
        else:
            raise AssertionError(f"config {name!r} loads as no verb's config: {errors}")


@pytest.mark.parametrize("verb", [v for v, spec in cli.VERBS.items() if spec.config])
def test_every_verb_default_config_loads(verb):
    cfg = load_config(_load(verb), cli.VERBS[verb].default)
    assert dataclasses.is_dataclass(cfg)


def test_base_chain_and_overrides_merge(tmp_path):
    """``base:`` names a config (by name or path); the file's keys win over its base's, nested
    sections merge key by key, overrides win over both, and unset keys keep the dataclass's."""
    (tmp_path / "a.yaml").write_text("steps: 5\ninner: {rate: 0.25}\nbetas: [0.1, 0.2]\n")
    (tmp_path / "b.yaml").write_text(f"base: {tmp_path / 'a.yaml'}\nsteps: 7\nmode: b\n")
    cfg = load_config(Toy, tmp_path / "b.yaml", ["betas=[0.3]"])
    assert (cfg.steps, cfg.mode, cfg.inner.rate, cfg.betas, cfg.lr) == (7, "b", 0.25, (0.3,), 1e-3)
    (tmp_path / "c.yaml").write_text(f"base: {tmp_path / 'd.yaml'}\n")
    (tmp_path / "d.yaml").write_text(f"base: {tmp_path / 'c.yaml'}\n")
    with pytest.raises(ConfigError, match="its own base"):
        load_config(Toy, tmp_path / "c.yaml")
    (tmp_path / "e.yaml").write_text("base: no_such_config\n")
    with pytest.raises(ConfigError, match="no_such_config"):
        load_config(Toy, tmp_path / "e.yaml")


def test_shipped_tiny_config_inherits_from_its_base():
    from a2a_jax.train.indomain import IndomainTrainConfig

    paper, tiny = load_config(IndomainTrainConfig, "indomain"), load_config(IndomainTrainConfig, "indomain_tiny")
    assert read("indomain_tiny")["base"] == "indomain"
    assert tiny.model.latent_size == 16 and tiny.schedule == paper.schedule and tiny.optim.b2 == paper.optim.b2


def test_nested_sections_start_from_the_parents_default():
    """EvalPlanConfig's sampler defaults to guidance=None (the mode's paper value); a config that
    sets only sampler.num_steps keeps that, not SamplerConfig's own 2.5."""
    from a2a_jax.eval.plan_success import EvalPlanConfig

    assert load_config(EvalPlanConfig, "eval_plan", ["sampler.num_steps=3"]).sampler.guidance is None


def read(name):
    import yaml

    from a2a_jax.config import config_path

    return yaml.safe_load(config_path(name).read_text()) or {}


def test_shipped_configs_do_not_restate_defaults():
    """Each key a shipped config sets changes the value it would have without it (from its base, or
    the dataclass): the paper's defaults live in one place."""
    from a2a_jax.config import startable_configs, to_dict

    owner = {}
    for verb, spec in cli.VERBS.items():
        if spec.config:
            for name in startable_configs(_load(verb), spec.default):
                owner.setdefault(name, _load(verb))
    from a2a_jax.pretrained import AnimateDiffConfig

    for name in config_names():
        raw = read(name)
        if not raw:
            continue
        cls = owner.get(name, AnimateDiffConfig)  # configs/paper/large/: a method's large model
        ref = to_dict(load_config(cls, raw["base"]) if "base" in raw else cls())
        mine = to_dict(load_config(cls, name))
        same = [key for key in _leaves({k: v for k, v in raw.items() if k != "base"})
                if _get(ref, key) is not None and _get(ref, key) == _get(mine, key)]
        assert not same, f"configs/{name}.yaml restates {same}; delete those keys"


def _leaves(tree, prefix=""):
    for key, value in tree.items():
        if isinstance(value, dict) and value:
            yield from _leaves(value, f"{prefix}{key}.")
        else:
            yield prefix + key


def _get(tree, key):
    for part in key.split("."):
        if not isinstance(tree, dict) or part not in tree:
            return None
        tree = tree[part]
    return list(tree) if isinstance(tree, tuple) else tree


def test_a_wheel_install_finds_every_config(tmp_path):
    """A non-editable install ships the configs: build the wheel, install it into a folder, and
    load configs from there in a fresh interpreter that puts that folder first."""
    import os
    import pathlib
    import shutil
    import subprocess
    import sys

    root, src = pathlib.Path(__file__).resolve().parents[1], tmp_path / "src"  # built in a copy: no build/ left
    for part in ("a2a_jax", "ports", "configs"):
        shutil.copytree(root / part, src / part, ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(root / "pyproject.toml", src)
    pip = [sys.executable, "-m", "pip", "-q"]
    subprocess.run([*pip, "wheel", "--no-deps", "--no-build-isolation", "-w", str(tmp_path / "dist"), str(src)],
                   check=True, capture_output=True, timeout=120, cwd=tmp_path)
    wheel = next((tmp_path / "dist").glob("a2a_jax-*.whl"))
    site = tmp_path / "site"
    subprocess.run([*pip, "install", "--no-deps", "--target", str(site), str(wheel)], check=True, capture_output=True,
                   timeout=120, cwd=tmp_path)
    code = ("import sys, a2a_jax.config as c\n"
            "from a2a_jax.train.indomain import IndomainTrainConfig\n"
            "assert c.__file__.startswith(sys.argv[1]), c.__file__\n"
            "assert c.load_config(IndomainTrainConfig, 'indomain_tiny').model.latent_size == 16\n"
            "print(len(c.config_names()), len(c.read_yaml('prompts')['metaworld']['tasks']))")
    proc = subprocess.run([sys.executable, "-c", code, str(site)], capture_output=True, text=True, timeout=120,
                          cwd=tmp_path, env={**os.environ, "PYTHONPATH": str(site), "OMP_WAIT_POLICY": "PASSIVE"})
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == [str(len(config_names())), "14"]


def test_pyproject_lists_every_package():
    """pyproject.toml lists its packages (the configs are mapped in from the top level): the list is
    every folder of a2a_jax/ and ports/ with an __init__.py, the configs and the prior's assets."""
    import pathlib
    import tomllib

    root = pathlib.Path(__file__).resolve().parents[1]
    listed = tomllib.loads((root / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"]
    tree = {".".join(p.parent.relative_to(root).parts) for part in ("a2a_jax", "ports")
            for p in (root / part).rglob("__init__.py")}
    assert sorted(listed) == sorted(tree | {"a2a_jax.configs", "a2a_jax.assets.prior"})


def test_a_large_model_is_named_one_way_and_checked_at_load(tmp_path):
    """Every verb's large model is an AnimateDiffConfig: fields over the field's default, or one name
    (a stack, a shipped config, a YAML file) resolved when the config loads; unknown keys, in the
    section or in a named file, are refused then."""
    from a2a_jax.eval.plan_success import EvalPlanConfig
    from a2a_jax.pretrained import ANIMATEDIFF, ANIMATELCM, resolve_large
    from a2a_jax.rewards.discriminate import DiscriminateConfig
    from a2a_jax.rewards.source import RewardConfig
    from ports.adaptation_config import DreamBoothConfig, FinetuneConfig

    sup = _load("supervise")
    assert load_config(sup, "tdmpc_metaworld").reward.large == ANIMATEDIFF
    assert load_config(sup, "tdmpc_metaworld", ["reward.large=animatelcm"]).reward.large == ANIMATELCM
    assert load_config(sup, "tdmpc_metaworld", ["reward.large.motion_adapter=runs/ft/motion_adapter"]).reward.large \
        == dataclasses.replace(ANIMATEDIFF, motion_adapter="runs/ft/motion_adapter")
    assert load_config(sup, "tdmpc_metaworld", ["reward.large=paper/large/finetuned"]).reward.large \
        == resolve_large("paper/large/finetuned")
    assert from_dict(RewardConfig, {"large": "animatelcm"}).large_family == "animatelcm"
    assert load_config(DiscriminateConfig, "discriminate", ["reward.large=animatelcm"]).reward.large == ANIMATELCM
    ft, db = load_config(FinetuneConfig, "finetune"), load_config(DreamBoothConfig, "dreambooth")
    assert ft.animatediff == db.animatediff == dataclasses.replace(ANIMATEDIFF, controlnet="", motion_lora="")
    assert load_config(FinetuneConfig, "finetune_tiny").animatediff.base == ""
    bad = tmp_path / "large.yaml"
    bad.write_text("motion_adapterr: runs/ft\n")
    for cls, name, key in ((sup, "tdmpc_metaworld", "reward.large"), (FinetuneConfig, "finetune", "animatediff"),
                           (DreamBoothConfig, "dreambooth", "animatediff")):
        with pytest.raises(ConfigError, match=r"unknown key\(s\) \['basee'\] in " + key.replace(".", r"\.")):
            load_config(cls, name, [f"{key}.basee=x"])
        with pytest.raises(ConfigError, match=f"{key}: unknown key.*motion_adapterr.*did you mean 'motion_adapter'"):
            load_config(cls, name, [f"{key}={bad}"])
    with pytest.raises(ConfigError, match=r"methods\.large: unknown key.*motion_adapterr"):
        load_config(EvalPlanConfig, "eval_plan", [f"methods=[{{name: ft, mode: finetune, large: {bad}}}]"])
    later = load_config(EvalPlanConfig, "eval_plan", [f"methods=[{{name: ft, mode: finetune, large: {tmp_path / 'no.yaml'}}}]"])
    assert later.methods[0].large.endswith("no.yaml")  # not there yet: eval-plan's checkpoint check names it


def test_overrides_set_fields_of_a_named_large_model(tmp_path):
    """A run changes some fields of a large model named by one string, keeping the rest of it: key=value
    overrides (and a file over its base) set fields of the named stack; eval-plan / fvd, whose
    methods name their models, take large_overrides for every method's AnimateDiff. Unknown keys
    and wrong types are refused at load, naming the key."""
    import functools

    import yaml

    from a2a_jax.config import parse_overrides
    from a2a_jax.eval.plan_success import EvalPlanConfig, method_large
    from a2a_jax.eval.video_quality import FvdConfig
    from a2a_jax.pretrained import ANIMATELCM, resolve_large

    small = dataclasses.replace(ANIMATELCM, latent_size=8, dtype="float32")
    sup = _load("supervise")
    assert load_config(sup, "paper/supervision_metaworld_animatelcm",
                       ["reward.large.latent_size=8", "reward.large.dtype=float32"]).reward.large == small
    (tmp_path / "small.yaml").write_text("base: paper/supervision_metaworld_animatelcm\n"
                                         "reward: {large: {latent_size: 8, dtype: float32}}\n")
    assert load_config(sup, tmp_path / "small.yaml").reward.large == small
    from ports.adaptation_config import DreamBoothConfig, FinetuneConfig

    for cls, name, key in ((FinetuneConfig, "finetune", "animatediff"), (DreamBoothConfig, "dreambooth", "animatediff"),
                           (_load("discriminate"), "discriminate", "reward.large")):  # a file names the stack
        (tmp_path / f"{name}.yaml").write_text(yaml.safe_dump({"base": name, **parse_overrides([f"{key}=animatelcm"])}))
        cfg = load_config(cls, tmp_path / f"{name}.yaml", [f"{key}.latent_size=8", f"{key}.dtype=float32"])
        assert functools.reduce(getattr, key.split("."), cfg) == small, name
    over = ["large_overrides.latent_size=8", "large_overrides.dtype=float32"]
    for cls, name in ((EvalPlanConfig, "paper/planning_metaworld"), (FvdConfig, "paper/fvd_freeform")):
        cfg = load_config(cls, name, over)
        for m in cfg.methods:
            assert method_large(m, cfg.large_overrides) == dataclasses.replace(resolve_large(m.large), latent_size=8,
                                                                                dtype="float32"), m.name
        assert method_large(cfg.methods[0], load_config(cls, name).large_overrides) == resolve_large(cfg.methods[0].large)
    with pytest.raises(ConfigError, match=r"^large_overrides: unknown key\(s\) \['latnt_size'\].*did you mean 'latent_size'"):
        load_config(EvalPlanConfig, "eval_plan", ["large_overrides.latnt_size=8"])
    with pytest.raises(ConfigError, match="^large_overrides: latent_size must be a whole number, got 'eight'"):
        load_config(FvdConfig, "fvd", ["large_overrides.latent_size=eight"])
    with pytest.raises(ConfigError, match=r"unknown key\(s\) \['latnt_size'\] in reward\.large"):
        load_config(sup, "paper/supervision_metaworld_animatelcm", ["reward.large.latnt_size=8"])


def test_help_reads_the_comments_of_inherited_fields():
    from a2a_jax.config import describe
    from ports.adaptation_config import FinetuneConfig

    meaning = {row.key: row.meaning for row in describe(FinetuneConfig)}
    assert meaning["precision"].startswith("autocast dtype") and meaning["steps"] == "optimizer steps in all"
    assert meaning["animatediff.base"].startswith("SD 1.5 folder")
