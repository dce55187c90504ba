"""The run core (a2a_jax.run_folder, a2a_jax.checkpoints, a2a_jax.train_loop): output-folder locks, the progress convention's ETA, the reward's
own prior strength, and user-caused failures in the data / training path ending as one line
through the CLI (exit 2). Fast: no model is compiled here."""

import dataclasses
import io
import json
import os
import signal
import subprocess
import sys

import numpy as np
import pytest

from a2a_jax import cli
from a2a_jax.checkpoints import CheckpointError, Checkpoints
from a2a_jax.composition import CompositionConfig
from a2a_jax.config import load_config
from a2a_jax.data.collect import CollectConfig, PolicySpec, build_manifest, plan_shards, shard_entry
from a2a_jax.data.format import write_manifest, write_npz
from a2a_jax.pretrained import AnimateDiffConfig
from a2a_jax.progress import Progress, eta_seconds
from a2a_jax.rewards.source import RewardConfig, reward_composition
from a2a_jax.run_folder import OutputLockedError, jsonl_keep, output_lock


def write_demos(root, size: int = 64, episodes: int = 2, steps: int = 6) -> CollectConfig:
    """A tiny dataset in the a2a-demos format (random frames, success at the last step) of
    collect_tiny's config with one expert policy; returns that config."""
    cfg = load_config(CollectConfig, "collect_tiny", [f"out={root}"])
    cfg = dataclasses.replace(cfg, policies=(PolicySpec("expert", 1.0, episodes),),
                              render=dataclasses.replace(cfg.render, height=size, width=size))
    rng = np.random.default_rng(0)
    plans, done = plan_shards(cfg), {}
    for plan in plans:
        e = plan.episodes
        success = np.zeros((e, steps), bool)
        success[:, -1] = True
        arrays = {"frames": rng.integers(0, 256, (e, steps + 1, size, size, 3), dtype=np.uint8),
                  "actions": rng.uniform(-1, 1, (e, steps, 4)).astype(np.float32),
                  "rewards": np.zeros((e, steps), np.float32), "success": success,
                  "length": np.full(e, steps, np.int32)}
        write_npz(root / plan.file, arrays)
        done[plan.file] = shard_entry(plan, arrays, root / plan.file)
    write_manifest(root, build_manifest(cfg, plans, done))
    return cfg


def damage_checkpoint(folder, how: str) -> None:
    """``flip``: 16 bytes of the largest file under ``folder`` inverted; ``truncate``: its
    metadata (orbax ``_METADATA``, torch ``state.json``) cut in half."""
    if how == "flip":
        path = max((p for p in folder.rglob("*") if p.is_file() and p.name != "checksums.json"),
                   key=lambda p: p.stat().st_size)
        data = bytearray(path.read_bytes())
        mid = len(data) // 2
        data[mid:mid + 16] = bytes(b ^ 0xFF for b in data[mid:mid + 16])
    else:
        path = next(p for p in folder.rglob("*") if p.name in ("_METADATA", "state.json"))
        data = path.read_bytes()[: path.stat().st_size // 2]
    path.write_bytes(bytes(data))


def run_cli(capsys, *argv) -> tuple[int, str]:
    rc = cli.main(list(argv))
    err = capsys.readouterr().err.strip()
    return rc, err


# ------------------------------------------------------------------------------------ locks


def test_a_second_writer_in_process_is_refused_by_pid(tmp_path):
    with output_lock(tmp_path / "run"):
        with pytest.raises(OutputLockedError, match=rf"run is being written by another a2a process \(pid {os.getpid()}\)"
                                                   r"; wait for it or choose another out_dir="):
            with output_lock(tmp_path / "run"):
                pass
    with output_lock(tmp_path / "run"):  # released on exit
        pass


def test_a_second_process_is_refused_and_kill_9_leaves_no_stale_lock(tmp_path):
    holder = subprocess.Popen(
        [sys.executable, "-c", "import sys, time; from a2a_jax.run_folder import output_lock\n"
         f"with output_lock({str(tmp_path / 'run')!r}):\n    print('locked', flush=True); time.sleep(60)"],
        stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "locked"
        with pytest.raises(OutputLockedError, match=rf"pid {holder.pid}\)"):
            with output_lock(tmp_path / "run"):
                pass
    finally:
        holder.send_signal(signal.SIGKILL)
        holder.wait()
    assert (tmp_path / "run" / ".lock").exists()  # the file stays; the kernel dropped the lock
    with output_lock(tmp_path / "run"):
        pass


def test_cli_refuses_a_locked_output_folder_in_one_line(tmp_path, capsys):
    demos = tmp_path / "demos"
    write_demos(demos)
    with output_lock(tmp_path / "idm"):
        rc, err = run_cli(capsys, "train-idm", "config=idm_tiny", f"data.path={demos}", f"out_dir={tmp_path / 'idm'}")
    assert rc == 2 and len(err.splitlines()) == 1 and "is being written by another a2a process" in err


def test_collect_refuses_an_unrelated_folder_and_another_configs_dataset(tmp_path, capsys):
    run = tmp_path / "a_training_run"
    (run / "checkpoints").mkdir(parents=True)
    rc, err = run_cli(capsys, "collect", "config=collect_tiny", f"out={run}")
    assert rc == 2 and len(err.splitlines()) == 1 and "holds no a2a dataset" in err and "checkpoints" in err
    demos = tmp_path / "demos"
    write_demos(demos)
    rc, err = run_cli(capsys, "collect", "config=collect_tiny", f"out={demos}", "seed=1")
    assert rc == 2 and len(err.splitlines()) == 1 and "another config" in err and str(demos) in err


def test_the_cli_refuses_a_second_writer_before_importing_the_verb(tmp_path):
    with output_lock(tmp_path / "run"):
        out = subprocess.run([sys.executable, "-c", "import sys; from a2a_jax import cli\n"
                              f"rc = cli.main(['train-indomain', 'out_dir={tmp_path / 'run'}'])\n"
                              "print(rc, 'a2a_jax.train.indomain' in sys.modules, 'jax' in sys.modules)"],
                             capture_output=True, text=True)
    assert out.stdout.split() == ["2", "False", "False"], out
    assert len(out.stderr.strip().splitlines()) == 1 and "is being written by another a2a process" in out.stderr


def test_collects_refusal_names_its_out_key(tmp_path, capsys):
    with output_lock(tmp_path / "demos"):
        rc, err = run_cli(capsys, "collect", "config=collect_tiny", f"out={tmp_path / 'demos'}")
    assert rc == 2 and len(err.splitlines()) == 1 and err.endswith("choose another out=") and "out_dir" not in err


@pytest.mark.parametrize("how", ["flip", "truncate"])
def test_checkpoints_that_do_not_verify_are_named_and_set_aside(tmp_path, capsys, how):
    store = Checkpoints(tmp_path / "run")
    state = {"w": np.arange(4096, dtype=np.float32)}
    for step in (1, 2):
        store.save(step, state)
    store.close()
    damage_checkpoint(store.folder(2), how)
    assert store.last_good() == 1 and "does not match its sha256" in store.problem(2)
    assert store.newest("t") == 1
    out = capsys.readouterr().out
    assert f"checkpoint step 2 in {store.root} does not verify" in out and "resuming from step 1" in out
    assert (tmp_path / "run" / "unverified_checkpoints" / "2").is_dir() and store.steps() == [1]  # nothing lost
    np.testing.assert_array_equal(store.restore(1, state)["w"], state["w"])
    damage_checkpoint(store.folder(1), how)
    with pytest.raises(CheckpointError, match=r"no checkpoint in .*checkpoints verifies \(step 1: .*\)"):
        store.newest("t")
    assert store.steps() == [1]  # a refusal moves nothing


def test_a_failed_start_leaves_no_folder_and_a_missing_data_path_is_one_line(tmp_path, capsys):
    out = tmp_path / "run"
    rc, err = run_cli(capsys, "train-indomain", "config=indomain_tiny", f"data.path={tmp_path / 'nowhere.npz'}",
                      f"out_dir={out}")
    assert rc == 2 and len(err.splitlines()) == 1 and "nowhere.npz" in err and "does not exist" in err, err
    assert not out.exists()
    demos = tmp_path / "demos"
    write_demos(demos)
    (demos / "manifest.json").unlink()
    rc, err = run_cli(capsys, "train-indomain", "config=indomain_tiny", f"data.path={demos}", f"out_dir={out}")
    assert rc == 2 and len(err.splitlines()) == 1 and str(demos / "manifest.json") in err, err
    assert not out.exists()


# ------------------------------------------------------------------------------------ errors


@pytest.mark.parametrize("damage", ["flip_byte", "delete_shard", "delete_manifest", "truncate_manifest"])
def test_damaged_dataset_ends_in_one_line_naming_the_file(tmp_path, capsys, damage):
    demos = tmp_path / "demos"
    write_demos(demos)
    shard = demos / "shards" / "drawer-open" / "expert-00000.npz"
    manifest = demos / "manifest.json"
    if damage == "flip_byte":
        data = bytearray(shard.read_bytes())
        data[len(data) // 2] ^= 0xFF
        shard.write_bytes(bytes(data))
        named = shard
    elif damage == "delete_shard":
        shard.unlink()
        named = shard
    elif damage == "delete_manifest":
        manifest.unlink()
        named = manifest
    else:
        manifest.write_text(manifest.read_text()[:100])
        named = manifest
    rc, err = run_cli(capsys, "train-idm", "config=idm_tiny", f"data.path={demos}", f"out_dir={tmp_path / 'idm'}")
    assert rc == 2 and len(err.splitlines()) == 1 and str(named) in err, err


def test_corrupt_latent_cache_ends_in_one_line_naming_it(tmp_path, capsys):
    from a2a_jax.data.latents import LatentClips, save_latent_cache

    cache = tmp_path / "cache.npz"
    save_latent_cache(cache, LatentClips(np.ones((2, 4, 16, 16, 4), np.float32), np.ones((2, 4, 32), np.float32),
                                         ("a", "b")))
    data = bytearray(cache.read_bytes())
    data[len(data) // 3] ^= 0xFF
    cache.write_bytes(bytes(data))
    rc, err = run_cli(capsys, "train-indomain", "config=indomain_tiny", f"data.path={cache}",
                      f"out_dir={tmp_path / 'run'}")
    assert rc == 2 and len(err.splitlines()) == 1 and str(cache) in err and "corrupt" in err, err


def test_jsonl_keep_drops_rows_past_the_step(tmp_path):
    path = tmp_path / "m.jsonl"
    path.write_text("".join(json.dumps({"step": s}) + "\n" for s in (1, 2, 3, 4)))
    assert [r["step"] for r in jsonl_keep(path, 2)] == [1, 2]
    assert path.read_text().splitlines() == ['{"step": 1}', '{"step": 2}']
    jsonl_keep(path, None)
    assert not path.exists()


# ---------------------------------------------------------------------------------- progress


class FakeClock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def test_eta_comes_from_steady_state_steps_only():
    clock, out = FakeClock(), io.StringIO()
    p = Progress("train", 10, clock=clock, stream=out, tty=False, every_s=1e9)
    clock.t = 100.0  # the first step: 100 s of compiling
    p.update(1, force=True)
    assert p.eta() is None and "1/10 (10%) -- steps/s eta --" in out.getvalue()
    for step in (2, 3, 4):
        clock.t += 2.0
        p.update(step)  # no line: neither forced nor every_s elapsed
    assert p.rate() == pytest.approx(0.5) and p.eta() == pytest.approx(12.0)  # 6 steps left at 0.5 steps/s
    p.update(4, force=True, loss=0.25)
    assert out.getvalue().splitlines()[-1] == "[train] 4/10 (40%) 0.5 steps/s eta 00:00:12 | loss 0.25"
    assert len(out.getvalue().splitlines()) == 2
    assert eta_seconds((100.0, 1), (106.0, 4), 10) == pytest.approx(12.0)  # would be 70 s counting the compile


def test_resumed_and_skipped_units_do_not_count_towards_the_rate():
    clock = FakeClock()
    p = Progress("collect", 6, unit="shards", clock=clock, emit=lambda line: None)
    clock.t = 50.0
    p.update(1)
    p.skip(3)  # two finished shards skipped
    clock.t = 60.0
    p.update(4)
    assert p.rate() == pytest.approx(0.1) and p.eta() == pytest.approx(20.0)


def test_terminal_progress_redraws_one_bar_line():
    clock, out = FakeClock(), io.StringIO()
    p = Progress("idm", 4, clock=clock, stream=out, tty=True)
    for step in range(1, 5):
        clock.t += 1.0
        p.update(step, what="training")
    p.close()
    text = out.getvalue()
    assert text.count("\r") == 4 and text.endswith("\n") and text.count("\n") == 1
    assert "[idm] training [####################] 4/4 (100%) 1 steps/s eta 00:00:00" in text


# ------------------------------------------------------------------------------ reward prior


def test_the_reward_has_its_own_prior_strength_default():
    ad = AnimateDiffConfig(base="sd15")
    lcm = AnimateDiffConfig(base="epicrealism", lcm_lora="animatelcm_lora")
    strength = lambda mode, large, **kw: reward_composition(
        RewardConfig(source="tadpole", composition=CompositionConfig(mode, **kw), large=large)).strength
    assert CompositionConfig("ipa").strength == 0.5 and CompositionConfig("pa").strength == 0.1  # planning
    assert strength("ipa", ad) == 0.1 and strength("pa", ad) == 0.1  # official supervision, AnimateDiff
    assert strength("ipa", lcm) == 0.2 and strength("pa", lcm) == 0.1  # AnimateLCM
    assert strength("ipa", ad, prior_strength=0.3) == 0.3  # an explicit value wins
    assert reward_composition(RewardConfig(source="tadpole", composition=CompositionConfig("vanilla"))).strength == 0.0

