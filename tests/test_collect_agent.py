"""``a2a collect agent=<run dir>``: demos rolled by a TD-MPC agent that ``a2a supervise`` trained.

A tiny agent trained for a few rounds on the MJX point mass (fast) carries the collection logic:
the recorded actions are the loaded agent's plans for the recorded states (not its untrained
init's), a killed collection resumes by skipping its finished shard, and missing or mismatched
runs are refused by name. A tiny humanoid-walk agent checks the DMC side through
configs/collect_dmc.yaml: shapes, frames from dm_control's camera 0, action repeat 2, and the
in-domain loader reading the dataset.
"""

import collections
import contextlib
import dataclasses
import pathlib
import shutil

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import yaml

from a2a_jax import prompts
from a2a_jax.config import ConfigError, load_config
from a2a_jax.data import format as fmt
from a2a_jax.data.collect import CollectConfig, PolicySpec, shard_key, validate
from a2a_jax.data.loaders import Demos, video_clips
from a2a_jax.envs.registry import make_task_env
from a2a_jax.envs.wrappers import ActionRepeat
from a2a_jax.rl import tdmpc
from a2a_jax.rl.agent import collect_demos, load_agent, planner_carry, planner_policy
from a2a_jax.rl.supervise import SuperviseConfig, train_run
from ports.render import RenderConfig

Obs = collections.namedtuple("Obs", "obs")


def files(root: pathlib.Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file() and p.name != ".lock"}


@contextlib.contextmanager
def pointmass_prompts():
    """The point mass is no paper task: give it a prompt row so a dataset of it can be written."""
    table = {**prompts.prompt_table(), "pointmass": prompts.TaskPrompts(
        "pointmass", "test", "a red dot reaching a green dot", "a red dot reaching a green dot", "a [D] dot",
        False, False)}
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(prompts, "prompt_table", lambda: table)
        yield


def supervised(root: pathlib.Path, task: str, overrides: list[str], seed: int = 0) -> pathlib.Path:
    """A ground-truth `a2a supervise` run of tdmpc_tiny + ``overrides``, in supervise's layout."""
    cfg = load_config(SuperviseConfig, "tdmpc_tiny", [f"out_dir={root}", f"tasks=[{task}]"] + overrides)
    run_dir = root / task / "ground_truth" / f"seed_{seed}"
    train_run(cfg, task, seed, run_dir)
    return run_dir


def planned_actions(agent, obs: np.ndarray, key, n_envs: int) -> np.ndarray:
    """(E, T, A): the agent's eval-mode plans on recorded ``obs`` (E, T+1, D), chained and keyed as
    :func:`collect.run_episodes` does (rows past E padded with zeros up to the batch ``n_envs``)."""
    act = jax.jit(planner_policy(agent.told, agent.step))
    padded = np.zeros((n_envs,) + obs.shape[1:], np.float32)
    padded[: len(obs)] = obs
    carry = planner_carry(agent, n_envs)
    k_act = jax.random.split(key)[1]
    out = []
    for t in range(obs.shape[1] - 1):
        action, carry = act(Obs(jnp.asarray(padded[:, t])), jax.random.fold_in(k_act, t), carry)
        out.append(np.asarray(action)[: len(obs)])
    return np.stack(out, 1)


# --------------------------------------------------------------------------------- point mass

PM_RUN = ["train_steps=400", "tdmpc.seed_steps=200", "eval_every=400", "eval_episodes=4", "gif_episodes=0",
          "ckpt_every=1"]


def pm_config(out, agent, **changes) -> CollectConfig:
    cfg = CollectConfig(out=str(out), tasks=("pointmass",), policies=(PolicySpec("expert", 1.0, 5),), batch_size=4,
                        max_steps=20, steps_after_success=None, render=RenderConfig(16, 16), agent=str(agent))
    return dataclasses.replace(cfg, **changes)


@pytest.fixture(scope="module")
def pm_run(tmp_path_factory) -> pathlib.Path:
    return supervised(tmp_path_factory.mktemp("supervise"), "pointmass", PM_RUN)


@pytest.fixture(scope="module")
def pm_demos(pm_run, tmp_path_factory) -> pathlib.Path:
    root = tmp_path_factory.mktemp("demos") / "pm"
    with pointmass_prompts():
        collect_demos(pm_config(root, pm_run), log=lambda _: None)
    return root


def test_agent_demos_are_the_trained_agents_plans(pm_run, pm_demos):
    manifest = fmt.read_manifest(pm_demos)
    assert manifest["complete"] and manifest["config"]["agent"] == str(pm_run)
    assert manifest["config"]["agent_step"] == 400 and "physics" not in manifest["config"]
    assert [e["file"] for e in manifest["shards"]] == ["shards/pointmass/expert-00000.npz",
                                                       "shards/pointmass/expert-00001.npz"]
    agent = load_agent(pm_run, "pointmass")
    assert agent.step == 400 and agent.action_repeat == 1
    k_init = jax.random.split(jax.random.key(0))[0]  # train_run's init of seed 0
    untrained = dataclasses.replace(agent, params=tdmpc.init_agent(agent.told, k_init).params)
    for entry in manifest["shards"]:
        s = fmt.read_shard(pm_demos, entry)
        e = entry["episodes"]
        assert s["frames"].shape == (e, 21, 16, 16, 3) and s["frames"].dtype == np.uint8
        assert s["actions"].shape == (e, 20, 2) and s["obs"].shape == (e, 21, 6) and s["rewards"].shape == (e, 20)
        assert (s["length"] == 20).all()
        assert (s["frames"].std(1) > 0).any((1, 2, 3)).all()  # every episode's frames change over time
        key = shard_key(0, "pointmass", "expert", entry["index"])
        np.testing.assert_allclose(s["actions"], planned_actions(agent, s["obs"], key, 4), atol=1e-6)
        assert np.abs(s["actions"] - planned_actions(untrained, s["obs"], key, 4)).max() > 0.1
        # the rewards are the env's for those states (reward of the state after each step)
        target, pos = s["obs"][:, 1:, 4:], s["obs"][:, 1:, :2]
        np.testing.assert_allclose(s["rewards"], 1 - np.tanh(5 * np.linalg.norm(pos - target, axis=-1)), atol=1e-5)


def test_killed_collection_resumes_skipping_finished_shards(pm_run, pm_demos, tmp_path, monkeypatch, kill_collect):
    root = tmp_path / "cut"
    with pointmass_prompts():
        kill_collect(at=2)
        with pytest.raises(KeyboardInterrupt):
            collect_demos(pm_config(root, pm_run), log=lambda _: None)
        monkeypatch.undo()
        assert sorted(files(root)) == ["manifest.json", "shards/pointmass/expert-00000.npz"]
        lines = []
        reports = collect_demos(pm_config(root, pm_run), log=lines.append)
        assert [r.skipped for r in reports] == [True, False]
        assert "shards/pointmass/expert-00000.npz: done before, skipped" in lines[1]
        assert files(root) == files(pm_demos)
        # the dataset is the step-400 agent's: finishing it with the older checkpoint is refused
        with pytest.raises(fmt.DatasetError, match=r"differs in \['agent_step'\].*agent_step= to finish"):
            collect_demos(pm_config(root, pm_run, agent_step=200), log=lambda _: None)


def test_missing_or_mismatched_agents_are_refused(pm_run, tmp_path):
    with pointmass_prompts():
        with pytest.raises(FileNotFoundError, match=f"no a2a supervise run at '{tmp_path / 'nothing'}'"):
            collect_demos(pm_config(tmp_path / "a", tmp_path / "nothing"), log=lambda _: None)
        bare = tmp_path / "runs" / "pointmass" / "ground_truth" / "seed_0"
        bare.mkdir(parents=True)
        shutil.copy(pm_run / "config.yaml", bare)
        with pytest.raises(FileNotFoundError, match=f"agent '{bare}' \\(pointmass\\) has no checkpoint"):
            collect_demos(pm_config(tmp_path / "b", bare), log=lambda _: None)
        with pytest.raises(FileNotFoundError, match=r"no checkpoint at agent step 300; it has \[200, 400\]"):
            collect_demos(pm_config(tmp_path / "c", pm_run, agent_step=300), log=lambda _: None)
        with pytest.raises(ConfigError, match=r"action_repeat 2 differs from agent .* \(1: it acts every 1"):
            collect_demos(pm_config(tmp_path / "d", pm_run, action_repeat=2), log=lambda _: None)
        wider = tmp_path / "wide" / "pointmass" / "ground_truth" / "seed_0"
        shutil.copytree(pm_run, wider)
        saved = yaml.safe_load((wider / "config.yaml").read_text())
        saved["tdmpc"]["latent_dim"] = 24
        (wider / "config.yaml").write_text(yaml.safe_dump(saved))
        with pytest.raises(ValueError, match=r"checkpoint 400 does not fit pointmass's TOLD \(9 parameters differ, "
                           r"first: \['dynamics'\]\['Dense_0'\]\['kernel'\]: checkpoint \(18, 64\), .* \(26, 64\)"):
            collect_demos(pm_config(tmp_path / "e", wider), log=lambda _: None)
    with pytest.raises(ValueError, match=rf"agent '{pm_run}' was trained on 'pointmass', not on 'dmc-humanoid-walk'"):
        collect_demos(pm_config(tmp_path / "f", pm_run, tasks=("dmc-humanoid-walk",)), log=lambda _: None)
    assert not (tmp_path / "nothing").exists()  # refusing a run creates nothing there
    for agent, change, match in ((pm_run, dict(tasks=("pointmass", "dmc-dog-walk")), "one task it was trained on"),
                                 (pm_run, dict(policies=(PolicySpec("half", 0.5, 2),)), "p_expert 1.0"),
                                 ("", dict(tasks=("dmc-humanoid-walk",)), "need agent=")):
        with pytest.raises(ConfigError, match=match):
            validate(pm_config("unused", agent, **change))
    with pytest.raises(ConfigError, match=r"\['pointmass'\] have no prompts"):
        validate(pm_config("unused", pm_run))


def test_action_repeat_env_sums_rewards_of_repeated_steps():
    env = make_task_env("pointmass")
    s0 = env.reset(jax.random.key(1), 3)
    a = jnp.full((3, 2), 0.7)
    once = env.step(s0, a)
    twice = env.step(once, a)
    repeated = ActionRepeat(env, 2).step(s0, a)
    np.testing.assert_allclose(repeated.obs, twice.obs, atol=1e-6)
    np.testing.assert_allclose(repeated.reward, once.reward + twice.reward, rtol=1e-6)
    assert ActionRepeat(env, 2).render(repeated, RenderConfig(8, 8)).shape == (3, 8, 8, 3)


# ------------------------------------------------------------------------------- DMC humanoid

# one round of random actions, no update (the point mass tests cover training): a checkpoint of
# humanoid's shapes at agent step 12
DMC_RUN = ["n_envs=2", "episode_length=6", "action_repeat=2", "train_steps=12", "tdmpc.seed_steps=24",
           "eval_episodes=2", "gif_episodes=0"]


def test_dmc_demos_through_collect_dmc_config(tmp_path):
    run_dir = supervised(tmp_path / "supervise", "dmc-humanoid-walk", DMC_RUN)
    cfg = load_config(CollectConfig, "collect_dmc", [
        f"agent={run_dir}", f"out={tmp_path / 'demos'}", "policies=[{name: expert, p_expert: 1.0, episodes: 3}]",
        "batch_size=2", "max_steps=5", "render.height=48", "render.width=48"])
    assert cfg.action_repeat == 2 and cfg.render.camera == "back" and cfg.steps_after_success is None
    collect_demos(cfg, log=lambda _: None)
    demos = Demos(cfg.out)
    assert demos.manifest["prompts"]["dmc-humanoid-walk"]["in_domain"] == "a humanoid walking"
    agent = load_agent(run_dir, "dmc-humanoid-walk")
    env = make_task_env("dmc-humanoid-walk")
    for entry in demos.manifest["shards"]:
        s = fmt.read_shard(cfg.out, entry)
        e = entry["episodes"]
        assert s["frames"].shape == (e, 6, 48, 48, 3) and s["actions"].shape == (e, 5, 21)
        assert s["obs"].shape == (e, 6, 67) and s["qpos"].shape == (e, 6, 28) and (s["length"] == 5).all()
        assert (s["frames"].std(1) > 0).any((1, 2, 3)).all()
        for t in (0, 5):  # frames are dm_control camera 0's render of the recorded state
            np.testing.assert_array_equal(s["frames"][:, t], env.render_qpos(s["qpos"][:, t], cfg.render))
        key = shard_key(0, "dmc-humanoid-walk", "expert", entry["index"])
        np.testing.assert_allclose(s["actions"], planned_actions(agent, s["obs"], key, 2), atol=1e-6)
    eps = demos.episodes()
    assert eps.frames.shape == (3, 6, 48, 48, 3) and list(eps.task) == ["dmc-humanoid-walk"] * 3
    batch = next(video_clips(eps, batch_size=2))
    assert batch["video"].shape == (2, 9, 48, 48, 3) and list(batch["in_domain"]) == ["a humanoid walking"] * 2
