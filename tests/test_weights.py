"""`a2a weights`: per paper table, the public checkpoint folders and files present or missing."""

import pathlib

import pytest

from a2a_jax.cli import main
from a2a_jax.config import CONFIG_DIR, ConfigError
from a2a_jax.weights import CHECKPOINTS, PAPER_TABLES, WeightsConfig, report


def _touch(root: pathlib.Path, folder: str, skip: str = "") -> None:
    for f in (alternatives[0] for alternatives in CHECKPOINTS[folder][1]):
        if f != skip:
            (root / folder / f).parent.mkdir(parents=True, exist_ok=True)
            (root / folder / f).write_bytes(b"x")


def test_every_paper_config_has_a_table_entry():
    assert sorted(PAPER_TABLES) == sorted(p.stem for p in (CONFIG_DIR / "paper").glob("*.yaml"))


def test_lists_present_incomplete_and_missing_per_table(tmp_path, capsys):
    for folder in ("stable-diffusion-v1-5", "animatediff-motion-adapter-v1-5-3", "animatediff-sparsectrl-rgb"):
        _touch(tmp_path, folder)
    _touch(tmp_path, "animatediff-motion-lora-v1-5-3")
    _touch(tmp_path, "AnimateLCM", skip="AnimateLCM_sd15_t2v_lora.safetensors")
    text, complete = report(WeightsConfig(root=str(tmp_path)))
    assert not complete
    assert "table planning_metaworld: ready" in text
    assert "table planning_animatelcm: missing epiCRealism, AnimateLCM" in text
    assert "incomplete AnimateLCM/" in text and "missing AnimateLCM/AnimateLCM_sd15_t2v_lora.safetensors" in text
    assert "missing    epiCRealism/" in text and "missing epiCRealism/unet/diffusion_pytorch_model.safetensors" in text
    assert main(["weights", f"root={tmp_path}", "table=planning_metaworld"]) == 0
    assert main(["weights", f"root={tmp_path}", "table=fvd_freeform"]) == 1
    assert "missing i3d/rgb_imagenet.pt" in capsys.readouterr().out
    with pytest.raises(ConfigError, match="unknown table 'nope'"):
        report(WeightsConfig(table="nope"))


def test_weights_and_the_loader_share_one_file_rule(tmp_path, capsys):
    """A zero-byte file is missing; tokenizer.json, .bin, sharded and fp16 files count, as for the loader."""
    from a2a_jax.weights import base_required
    from ports.animatediff import check_folder

    root = tmp_path / "stable-diffusion-v1-5"
    files = {"model_index.json": b"{}", "unet/config.json": b"{}", "unet/diffusion_pytorch_model.fp16.safetensors": b"x",
             "vae/config.json": b"{}", "vae/diffusion_pytorch_model.fp16.bin": b"x", "text_encoder/config.json": b"{}",
             "text_encoder/model.fp16.safetensors.index.json": b'{"weight_map": {"a": "model-1.safetensors"}}',
             "text_encoder/model-1.safetensors": b"x", "tokenizer/tokenizer.json": b"{}",
             "scheduler/scheduler_config.json": b"{}"}
    for name, data in files.items():
        (root / name).parent.mkdir(parents=True, exist_ok=True)
        (root / name).write_bytes(data)
    assert "present    stable-diffusion-v1-5/" in report(WeightsConfig(root=str(tmp_path)))[0]
    check_folder(str(root), "base", base_required("fp16"))  # the loader takes the same folder
    (root / "text_encoder/model-1.safetensors").write_bytes(b"")  # an empty shard
    (root / "vae/diffusion_pytorch_model.fp16.bin").write_bytes(b"")  # an empty file
    text = report(WeightsConfig(root=str(tmp_path)))[0]
    assert "incomplete stable-diffusion-v1-5/" in text
    assert "missing stable-diffusion-v1-5/vae/diffusion_pytorch_model.fp16.bin is empty (0 bytes)" in text
    assert "text_encoder/model.fp16.safetensors.index.json names shard model-1.safetensors, which is empty" in text
    with pytest.raises(FileNotFoundError, match="diffusion_pytorch_model.fp16.bin is empty"):
        check_folder(str(root), "base", base_required("fp16"))
    assert main(["weights", f"root={tmp_path}", "table=planning_metaworld"]) == 1
    assert "vae/diffusion_pytorch_model.fp16.bin is empty (0 bytes)" in capsys.readouterr().out
