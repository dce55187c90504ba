"""TD-MPC in JAX: prioritized replay semantics, planning shapes, learning a small MJX task with
the ground-truth reward, and a killed + resumed run equal to an uninterrupted one."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from a2a_jax.config import load_config
from a2a_jax.envs.registry import make_task_env
from a2a_jax.rl import tdmpc
from a2a_jax.rl.supervise import SuperviseConfig, run_episodes, train_run

TINY = tdmpc.TDMPCConfig(iterations=2, num_samples=32, num_elites=4, horizon=3, batch_size=8, enc_dim=16,
                         mlp_dim=32, latent_dim=8, seed_steps=0)


def test_replay_priorities_and_per_sampling():
    replay = tdmpc.init_replay(64, 3, 2)
    obs = jnp.arange(2 * 11 * 3, dtype=jnp.float32).reshape(2, 11, 3)
    act = jnp.ones((2, 10, 2))
    rew = jnp.arange(20, dtype=jnp.float32).reshape(2, 10)
    replay = tdmpc.add_episodes(replay, obs, act, rew, horizon=3)
    prio = np.asarray(replay.priority)
    assert int(replay.size) == 20
    # first episodes get priority 1, each episode's last `horizon` rows 0, unfilled rows 0
    np.testing.assert_array_equal(prio[:20], np.tile([1.0] * 7 + [0.0] * 3, 2))
    assert prio[20:].sum() == 0
    np.testing.assert_array_equal(np.asarray(replay.next_obs[9]), np.asarray(obs[0, 10]))
    np.testing.assert_array_equal(np.asarray(replay.obs[10]), np.asarray(obs[1, 0]))
    # new episodes enter at the current max priority
    replay = replay.replace(priority=replay.priority.at[3].set(5.0))
    replay = tdmpc.add_episodes(replay, obs, act, rew, horizon=3)
    assert float(replay.priority[20]) == 5.0 and float(replay.priority[29]) == 0.0
    with pytest.raises(ValueError, match="replay buffer full"):
        tdmpc.check_capacity(replay, 40)
    # PER: no zero-priority row, sampling without replacement, (size p)^-beta / max weights,
    # sub-trajectories of horizon + 1 consecutive rows
    cfg = TINY
    counts = np.zeros(64)
    for i in range(300):
        idx, w, o, no, a, r = tdmpc.sample_batch(cfg, replay, jax.random.key(i))
        idx = np.asarray(idx)
        assert len(set(idx.tolist())) == cfg.batch_size
        assert (np.asarray(replay.priority)[idx] > 0).all()
        assert no.shape == (4, 8, 3) and r.shape == (4, 8)
        np.testing.assert_array_equal(np.asarray(r[2]), np.asarray(replay.reward)[idx + 2])
        p = np.asarray(replay.priority) ** cfg.per_alpha
        p = p / p.sum()
        want = (int(replay.size) * p[idx]) ** -cfg.per_beta
        np.testing.assert_allclose(np.asarray(w), want / want.max(), rtol=1e-5)
        counts[idx] += 1
    assert counts[3] > counts[4]  # the priority-5 row is drawn more often


def test_plan_shapes_and_bounds():
    told = tdmpc.TOLD(TINY, obs_dim=5, action_dim=2)
    agent = tdmpc.init_agent(told, jax.random.key(0))
    obs = jax.random.normal(jax.random.key(1), (3, 5))
    mean0 = jnp.zeros((3, TINY.horizon, 2))
    for h in (1, 3):
        a, mean = tdmpc.plan(told, agent.params, obs, mean0, jnp.bool_(True), 0, jax.random.key(2), horizon=h,
                             eval_mode=True)
        assert a.shape == (3, 2) and mean.shape == (3, TINY.horizon, 2)
        assert np.abs(np.asarray(a)).max() <= 1.0 and np.all(np.asarray(mean)[:, h:] == 0)
    assert tdmpc.planning_horizon(tdmpc.TDMPCConfig(), 0) == 1
    assert tdmpc.planning_horizon(tdmpc.TDMPCConfig(), 25000) == 5
    with pytest.raises(ValueError, match="num_elites"):
        tdmpc.TDMPCConfig(num_samples=16, num_elites=64)


def test_tdmpc_learns_pointmass(tmp_path):
    """Ground-truth reward, 2,400 agent steps: the planner beats random actions by far."""
    cfg = load_config(SuperviseConfig, "tdmpc_tiny", [f"out_dir={tmp_path}"])
    res = train_run(cfg, "pointmass", 0, tmp_path / "run")
    env = make_task_env("pointmass")
    told = tdmpc.TOLD(cfg.tdmpc, 6, 2)
    rand = run_episodes(env, told, res.agent.params, jax.random.key(7), n_envs=16, length=cfg.episode_length,
                        repeat=1, step=0, eval_mode=True, random_actions=True)
    random_return = float(np.asarray(rand["reward"]).sum(1).mean())
    final = res.evals[-1]
    assert final["return"] > 2.5 * random_return, (final, random_return)
    assert final["success_rate"] >= 75.0, final
    assert (tmp_path / "run" / f"rollout_{cfg.train_steps}.gif").exists()
    rows = [json.loads(line) for line in (tmp_path / "run" / "metrics.jsonl").read_text().splitlines()]
    assert len(rows) == cfg.rounds and np.isfinite(rows[-1]["value_loss"])


class Killed(Exception):
    pass


def test_resume_after_kill_equals_uninterrupted_run(tmp_path):
    over = ["train_steps=1000", "tdmpc.seed_steps=200", "eval_every=600", "ckpt_every=2", "eval_episodes=4"]
    cfg = load_config(SuperviseConfig, "tdmpc_tiny", over)
    full = train_run(cfg, "pointmass", 3, tmp_path / "full")

    def kill_after_round(r):
        if r == 2:  # round 3 done, newest checkpoint after round 2: round 3 must be redone
            raise Killed

    with pytest.raises(Killed):
        train_run(cfg, "pointmass", 3, tmp_path / "cut", on_round=kill_after_round)
    resumed_cfg = load_config(SuperviseConfig, "tdmpc_tiny", over + ["resume=true"])
    resumed = train_run(resumed_cfg, "pointmass", 3, tmp_path / "cut")
    assert resumed.start_round == 2
    for a, b in zip(jax.tree.leaves((full.agent, full.replay)), jax.tree.leaves((resumed.agent, resumed.replay))):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    read = lambda d, f: [json.loads(x) for x in (tmp_path / d / f).read_text().splitlines()]
    strip = lambda rows: [{k: v for k, v in r.items() if k != "steps_per_s"} for r in rows]
    assert strip(read("full", "metrics.jsonl")) == strip(read("cut", "metrics.jsonl"))
    assert read("full", "eval.jsonl") == read("cut", "eval.jsonl")
    with pytest.raises(Exception, match="resume=true"):
        train_run(cfg, "pointmass", 3, tmp_path / "cut")


def test_resume_falls_back_past_a_corrupt_checkpoint_to_the_same_result(tmp_path, capsys):
    from test_runs import damage_checkpoint

    from a2a_jax.checkpoints import CheckpointError, Checkpoints

    over = ["train_steps=1000", "tdmpc.seed_steps=200", "eval_every=600", "ckpt_every=2", "eval_episodes=4"]
    cfg = load_config(SuperviseConfig, "tdmpc_tiny", over)
    full = train_run(cfg, "pointmass", 3, tmp_path / "run")
    store = Checkpoints(tmp_path / "run")
    older, newest = store.steps()
    damage_checkpoint(store.folder(newest), "flip")
    resumed = train_run(load_config(SuperviseConfig, "tdmpc_tiny", over + ["resume=true"]), "pointmass", 3,
                        tmp_path / "run")
    assert f"checkpoint step {newest} in" in capsys.readouterr().out
    assert resumed.start_round == older // cfg.steps_per_round
    for a, b in zip(jax.tree.leaves((full.agent, full.replay)), jax.tree.leaves((resumed.agent, resumed.replay))):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    for step in store.steps():
        damage_checkpoint(store.folder(step), "truncate")
    with pytest.raises(CheckpointError, match="no checkpoint in .* verifies"):
        train_run(load_config(SuperviseConfig, "tdmpc_tiny", over + ["resume=true"]), "pointmass", 3, tmp_path / "run")


def test_tadpole_rewards_enter_the_replay_buffer(tmp_path):
    """A TADPoLe run on the point mass with a fake ε model and a pooling frame encoder: the
    buffer holds exactly the rewards of the recorded episodes' windows (not the env's reward)."""
    from a2a_jax.diffusion.schedule import make_schedule
    from a2a_jax.rewards.source import RewardSource
    from a2a_jax.rewards.tadpole import RewardModel, episode_rewards
    from a2a_jax.rl.supervise import run_parts

    def encode(frames):  # (B, 16, 16, 3) uint8 -> (B, 4, 4, 4)
        x = jnp.asarray(frames, jnp.float32) / 127.5 - 1.0
        x = x.reshape(x.shape[0], 4, 4, 4, 4, 3).mean((2, 4))
        return x @ jnp.array([[1.0, 0.0, 0.5, 0.0], [0.0, 1.0, 0.5, 0.0], [0.0, 0.0, 0.0, 1.0]])

    def pair(x, t, cond):
        return jnp.tanh(x + 0.5), jnp.tanh(0.5 * x)

    model = RewardModel(pair, make_schedule(), True, lambda prev: {})
    source = RewardSource(model, encode)
    over = ["train_steps=200", "tdmpc.seed_steps=1000", "reward.source=tadpole", "reward.tadpole.context_window=4",
            "reward.tadpole.stride=2", "eval_episodes=2", "gif_episodes=0"]
    cfg = load_config(SuperviseConfig, "tdmpc_tiny", over)
    parts = run_parts(cfg, "pointmass", cfg.mesh(), source)
    res = train_run(cfg, "pointmass", 5, tmp_path / "tad", parts)
    assert (parts.told.obs_dim, parts.told.action_dim) == (6, 2)
    key = jax.random.split(jax.random.key(5))[1]
    k_ep, k_reward = jax.random.split(jax.random.fold_in(key, 0), 4)[:2]
    ep = run_episodes(parts.env, parts.told, res.agent.params, k_ep, n_envs=4, length=50, repeat=1, step=0,
                      eval_mode=False, random_actions=True, frame_fn=parts.frame_fn)
    assert ep["latents"].shape == (4, 51, 4, 4, 4)
    assert parts.tadpole.noise_level == 700
    want = episode_rewards(model, parts.tadpole, ep["latents"], ep["success"], k_reward)
    got = np.asarray(res.replay.reward[:200]).reshape(4, 50)
    np.testing.assert_allclose(got, np.asarray(want), rtol=1e-6)
    assert not np.allclose(got, np.asarray(ep["reward"]))


def test_too_small_buffer_for_the_batch_is_refused(tmp_path):
    cfg = load_config(SuperviseConfig, "tdmpc_tiny", ["train_steps=200", "tdmpc.seed_steps=200", "tdmpc.batch_size=512"])
    with pytest.raises(ValueError, match="fewer than batch_size 512"):
        train_run(cfg, "pointmass", 0, tmp_path / "small")


def test_results_table_has_the_papers_layout():
    from a2a_jax.eval.rl_tables import results_table

    mw = [{"task": t, "method": m, "seed": s, "success_rate": v, "return": 0.0}
          for t, m, s, v in [("door-open", "ipa", 1, 100.0), ("door-open", "ipa", 2, 50.0), ("soccer", "ipa", 1, 10.0),
                             ("door-open", "vanilla", 1, 0.0), ("soccer", "vanilla", 1, 20.0)]]
    lines = results_table(mw).splitlines()
    assert [c.strip() for c in lines[0].split("|")[1:-1]] == ["Success Rate (%) w/", "door-open", "soccer", "Overall"]
    assert "Inverse Prob. Adaptation" in lines[2] and "75.0 ± 35.4" in lines[2] and "42.5" in lines[2]
    assert "Vanilla AnimateDiff" in lines[3] and lines[3].split("|")[-2].strip() == "10.0"
    dmc = [{"task": "dmc-dog-walk", "method": m, "seed": s, "success_rate": 0.0, "return": r}
           for m, s, r in [("dreambooth", 1, 100.0), ("dreambooth", 2, 140.0), ("pa", 1, 11.0)]]
    lines = results_table(dmc).splitlines()
    assert "Episode Return" in lines[0] and "Subject Customization" in lines[0] and "Prob. Adaptation" in lines[0]
    # sample std over seeds (ddof 1), as the planning tables; one seed shows the mean alone
    assert "120.0 ± 28.3" in lines[2] and lines[2].split("|")[-2].strip() == "11.0"


def test_physics_backend_is_part_of_the_resume_rule(tmp_path):
    """A run's ``physics`` is saved with it, and a resume on another physics backend is refused."""
    import dataclasses

    import yaml

    from a2a_jax.checkpoints import check_resumable
    from a2a_jax.config import ConfigError, to_dict
    from a2a_jax.envs.base import BackendConfig
    from a2a_jax.rl.supervise import RESUME_MUST_MATCH

    cfg = load_config(SuperviseConfig, "tdmpc_tiny", ["physics.backend=mujoco"])
    assert cfg.physics == BackendConfig("mujoco")
    (tmp_path / "config.yaml").write_text(yaml.safe_dump(to_dict(cfg), sort_keys=False))
    check_resumable(tmp_path, cfg, RESUME_MUST_MATCH)
    with pytest.raises(ConfigError, match="physics was BackendConfig.*'mujoco'.*now.*'mjx'"):
        check_resumable(tmp_path, dataclasses.replace(cfg, physics=BackendConfig("mjx")), RESUME_MUST_MATCH)
