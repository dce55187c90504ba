"""DMC humanoid / dog in MJX against dm_control (rewards, observations, resets, dynamics); the C
MuJoCo backend's own tests are in test_dmc_host.py.

The MJX tests compile one reset and one step program per domain and share them through
module-scoped fixtures (humanoid: ~3 min on a busy 2-core CPU on the first run; the XLA cache
under ~/.cache/a2a_jax/xla keeps them for later runs). The dog's MJX programs take 4-15 min to
compile on that CPU, so its end-to-end tests are marked slow (``-m slow``).
"""

from __future__ import annotations

import dataclasses
import types

import numpy as np
import pytest

pytest.importorskip("dm_control")

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import mujoco  # noqa: E402

from a2a_jax.envs.dmc import (  # noqa: E402
    TASKS,  # noqa: E402
    rewards,
    tasks,
)
from a2a_jax.envs.dmc.env import DmcConfig, DmcPhysicsConfig, make_env  # noqa: E402
from a2a_jax.envs.wrappers import ActionRepeat, action_repeat  # noqa: E402
from ports import dmc_mjx, dmc_ref  # noqa: E402
from ports.mjx_convert import candidate_pairs  # noqa: E402

TOL = dict(rtol=1e-5, atol=1e-5)
N_ENVS, N_STEPS = 2, 6


def mjx_env(task: str, **overrides):
    """The MJX env of ``task`` (``auto`` would pick C MuJoCo on a CPU)."""
    return make_env(DmcConfig(task=task, physics=DmcPhysicsConfig(backend="mjx"), **overrides))


def _jax_view(view) -> types.SimpleNamespace:
    return types.SimpleNamespace(**{k: jnp.asarray(v) for k, v in vars(view).items()})


def _dog_constants(model) -> tasks.DogConstants:
    layout = tasks.Layout.of(model)
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    heights = data.xpos[[layout.body["torso"], layout.body["pelvis"]], 2] * tasks.STAND_HEIGHT_FRACTION
    return tasks.DogConstants(tuple(map(float, heights)),
                              float(-model.opt.gravity[2] * model.body_subtreemass[layout.body["torso"]]))


# ---- pure functions vs dm_control (no MJX) ----
def test_tolerance_equals_dm_control():
    from dm_control.utils import rewards as ref

    x = np.linspace(-4, 4, 161)
    for kind in rewards.SIGMOIDS:
        for bounds, margin, value in [((0, 0), 1.0, 0.1), ((-1, 0.5), 2.0, 0.3), ((1, np.inf), 0.7, 0.0),
                                      ((-np.inf, 2), 0.0, 0.1)]:
            if value == 0 and kind not in ("linear", "quadratic", "cosine"):
                value = 0.05
            got = np.asarray(rewards.tolerance(jnp.asarray(x), bounds, margin, kind, value))
            want = ref.tolerance(x, bounds, margin, kind, value)
            np.testing.assert_allclose(got, want, atol=1e-6, err_msg=f"{kind} {bounds} {margin} {value}")
    with pytest.raises(ValueError, match="sigmoid"):
        rewards.tolerance(0.5, (0, 0), 1.0, "sigmoidal")
    with pytest.raises(ValueError, match="value_at_1"):
        rewards.tolerance(0.5, (0, 0), 1.0, "gaussian", 0.0)


@pytest.mark.parametrize("task", sorted(TASKS))
def test_reward_and_obs_equal_dm_control_on_reference_states(task):
    """The JAX task functions, fed dm_control's own physics data, give its reward and flat
    observation (sampled states of a random-action reference rollout)."""
    domain, kind = TASKS[task]
    model = dmc_mjx.original_model(domain)
    layout = tasks.Layout.of(model)
    actions = np.random.default_rng(1).uniform(-1, 1, (24, model.nu))
    ref = dmc_ref.reference_rollout(task, actions, seed=7)
    for t in (0, 3, 11, 23):
        view = _jax_view(ref["views"][t + 1])
        if domain == "humanoid":
            obs = tasks.humanoid_obs(layout, view)
            reward, _ = tasks.humanoid_reward(layout, view, tasks.HUMANOID_SPEEDS[kind])
        else:
            obs = tasks.dog_obs(layout, view)
            reward, _ = tasks.dog_reward(layout, view, tasks.DOG_SPEEDS[kind], _dog_constants(model))
        np.testing.assert_allclose(np.asarray(obs), ref["obs"][t + 1], **TOL, err_msg=f"{task} obs, step {t}")
        np.testing.assert_allclose(float(reward), ref["reward"][t], **TOL, err_msg=f"{task} reward, step {t}")
    assert ref["reward"].std() > 0  # the sampled states are not all alike


@pytest.mark.parametrize("domain", dmc_mjx.DOMAINS)
def test_obs_layout_is_dm_controls(domain):
    task = {"humanoid": "dmc-humanoid-walk", "dog": "dmc-dog-walk"}[domain]
    spec = dmc_ref.make_reference_env(task).observation_spec()
    layout = tasks.obs_layout(domain, dmc_mjx.original_model(domain))
    assert list(layout) == list(spec)
    assert [s.stop - s.start for s in layout.values()] == [int(np.prod(v.shape)) for v in spec.values()]


def test_converted_models_keep_suite_timing_and_tree():
    humanoid, dog = dmc_mjx.suite_timing("humanoid"), dmc_mjx.suite_timing("dog")
    assert (humanoid.timestep, humanoid.n_sub_steps, humanoid.episode_steps) == (0.005, 5, 1000)
    assert (dog.timestep, dog.n_sub_steps, dog.episode_steps) == (0.005, 3, 1000)
    for domain in dmc_mjx.DOMAINS:
        model, report = dmc_mjx.converted(domain)
        suite = dmc_mjx.original_model(domain)
        assert model.opt.timestep == suite.opt.timestep and model.opt.solver == suite.opt.solver
        np.testing.assert_array_equal(model.body_mass, suite.body_mass)
        assert report["candidate pairs"][1] <= report["candidate pairs"][0]
        mjx_types = {int(t) for t in model.geom_type[np.unique(candidate_pairs(model))]}
        assert int(mujoco.mjtGeom.mjGEOM_ELLIPSOID) not in mjx_types


def test_bad_task_names_and_action_shapes():
    with pytest.raises(KeyError, match="dmc-cat-walk.*dmc-dog-walk"):
        make_env("dmc-cat-walk")
    with pytest.raises(ValueError, match="action repeat"):
        ActionRepeat(make_env("dmc-humanoid-walk"), 0)
    with pytest.raises(KeyError, match="not a DMC task"):
        dmc_ref.make_reference_env("humanoid")
    env = make_env("dmc-humanoid-walk")
    state = jax.eval_shape(lambda k: env._reset(k, 3), jax.random.PRNGKey(0))  # traced, not compiled
    with pytest.raises(ValueError, match=r"\(3, 21\).*\(3, 17\)"):
        env.step(state, jnp.zeros((3, 17)))
    with pytest.raises(ValueError, match=r"\(3, 21\).*\(21,\)"):
        env.step(state, jnp.zeros(21))


@pytest.mark.parametrize("task", ["dmc-humanoid-walk", "dmc-dog-walk"])
def test_render_equals_dm_control_camera_0_and_natural_look_is_grass(task):
    """Frames equal dm_control's ``physics.render(camera_id=0)`` pixel for pixel (the tracking
    camera Video-TADPoLe renders); the natural look turns the floor green."""

    env = make_env(task)
    ref = dmc_ref.make_reference_env(task, seed=2)
    ref.reset()
    for a in np.random.default_rng(0).uniform(-1, 1, (5, env.action_dim)):
        ref.step(a)
    qpos = ref.physics.data.qpos[None]
    view = dataclasses.replace(env.default_render_config(), height=64, width=64)
    assert view.natural_look  # the default wherever frames feed a video model
    suite_look = dataclasses.replace(view, natural_look=False)
    np.testing.assert_array_equal(env.render_qpos(qpos, suite_look)[0], ref.physics.render(64, 64, camera_id=0))
    natural = env.render_qpos(qpos, view)[0].astype(int)
    floor = natural[40:]  # lower part of the frame: ground
    green = (floor[..., 1] > floor[..., 0] + 20) & (floor[..., 1] > floor[..., 2] + 20)
    assert green.mean() > 0.5



def test_reward_frames_of_the_own_view_take_their_size():
    """reward.frames with camera '' (the DMC tables') is the env's own view (camera 0, natural look)
    at reward.frames' height x width, so a run can shrink the scored frames."""
    from a2a_jax.rewards.source import FrameConfig, frame_render_config

    env = make_env("dmc-dog-walk")
    view = frame_render_config(FrameConfig(height=32, width=24, camera=""), env)
    assert view == dataclasses.replace(env.default_render_config(), height=32, width=24)
    assert env.render(env.reset(jax.random.key(0), 1), view).shape == (1, 32, 24, 3)


def test_frames_stay_right_after_many_render_configs():
    """Host renderers live as long as the process: with an evicting cache of 4, the fifth
    config freed a GL context, and later frames came out garbled (measured: mean 192 vs 63)."""
    env = make_env("dmc-humanoid-walk")
    ref = dmc_ref.make_reference_env("dmc-humanoid-walk", seed=2)
    ref.reset()
    qpos = ref.physics.data.qpos[None]
    base = dataclasses.replace(env.default_render_config(), natural_look=False)
    for size in (16, 24, 32, 40, 56):
        env.render_qpos(qpos, dataclasses.replace(base, height=size, width=size))
    np.testing.assert_array_equal(env.render_qpos(qpos, dataclasses.replace(base, height=72, width=72))[0],
                                  ref.physics.render(72, 72, camera_id=0))

# ---- MJX end to end ----
def _mjx_rollout(task: str):
    env = mjx_env(task)
    state = jax.device_put(env.reset(jax.random.PRNGKey(3), N_ENVS))
    actions = np.random.default_rng(5).uniform(-1, 1, (N_STEPS, N_ENVS, env.action_dim)).astype(np.float32)
    states = [state]
    for a in actions:
        states.append(env.step(states[-1], a))
    return env, jax.device_get(states), actions


@pytest.fixture(scope="module")
def humanoid_rollout():
    return _mjx_rollout("dmc-humanoid-walk")


@pytest.fixture(scope="module")
def dog_rollout():
    return _mjx_rollout("dmc-dog-walk")


def _cpu_track(env, states, actions) -> np.ndarray:
    """Max |qpos(MJX) - qpos(CPU MuJoCo, converted model)| per control step, same actions."""
    model = env.mj_model
    errors = []
    for i in range(N_ENVS):
        data = mujoco.MjData(model)
        data.qpos[:], data.qvel[:] = states[0].data.qpos[i], states[0].data.qvel[i]
        data.act[:] = states[0].data.act[i]
        mujoco.mj_forward(model, data)
        row = []
        for t, a in enumerate(actions):
            data.ctrl[:] = a[i]
            mujoco.mj_step(model, data, env.n_sub_steps)
            row.append(np.abs(data.qpos - states[t + 1].data.qpos[i]).max())
        errors.append(row)
    return np.asarray(errors)


def test_humanoid_reset_is_dm_controls_distribution_support(humanoid_rollout):
    env, states, _ = humanoid_rollout
    suite = dmc_mjx.original_model("humanoid")
    data = mujoco.MjData(suite)
    qpos = states[0].data.qpos
    assert not np.allclose(qpos[0], qpos[1])
    for q in qpos:
        data.qpos[:] = q
        mujoco.mj_forward(suite, data)
        assert data.ncon == 0  # contact-free in the suite's full collision model
        np.testing.assert_allclose(q[:3], suite.qpos0[:3], atol=1e-6)  # root position kept
        np.testing.assert_allclose(np.linalg.norm(q[3:7]), 1.0, atol=1e-5)
        hinge = suite.jnt_type == mujoco.mjtJoint.mjJNT_HINGE
        low, high = suite.jnt_range[hinge].T
        angles = q[suite.jnt_qposadr[hinge]]
        assert np.all(angles >= low - 1e-6) and np.all(angles <= high + 1e-6)
    np.testing.assert_array_equal(states[0].data.qvel, 0)


def test_humanoid_mjx_obs_and_reward_equal_dm_control(humanoid_rollout):
    """dm_control's reward and observation at MJX's states equal what the MJX env reports."""
    env, states, actions = humanoid_rollout
    ref_env = dmc_ref.make_reference_env("dmc-humanoid-walk")
    ref_env.reset()
    for t in (1, 3, N_STEPS):
        for i in range(N_ENVS):
            d = states[t].data
            want = dmc_ref.evaluate_at(ref_env, d.qpos[i], d.qvel[i], d.act[i], actions[t - 1][i])
            np.testing.assert_allclose(states[t].obs[i], want["obs"], **TOL, err_msg=f"obs step {t} env {i}")
            np.testing.assert_allclose(states[t].reward[i], want["reward"], **TOL, err_msg=f"reward step {t}")
    assert states[N_STEPS].steps.tolist() == [N_STEPS] * N_ENVS and not states[N_STEPS].truncated.any()


def test_humanoid_mjx_tracks_cpu_mujoco(humanoid_rollout):
    errors = _cpu_track(*humanoid_rollout)
    assert errors.max() < 1e-3, errors


@pytest.mark.slow
def test_dog_reset_is_dm_controls(dog_rollout):
    env, states, _ = dog_rollout
    d = states[0].data
    suite = dmc_mjx.original_model("dog")
    np.testing.assert_allclose(d.qpos[:, 7:], np.broadcast_to(suite.qpos0[7:], d.qpos[:, 7:].shape), atol=1e-6)
    np.testing.assert_allclose(d.qpos[:, 4:6], 0, atol=1e-7)  # heading only
    np.testing.assert_allclose(np.linalg.norm(d.qpos[:, 3:7], axis=1), 1, atol=1e-6)
    low, high = suite.actuator_ctrlrange.T
    assert np.all(d.act >= low) and np.all(d.act <= high) and d.act.std() > 0
    moving = np.abs(d.qvel[:, [0, 1, 5]]) > 0
    assert moving.all() and np.count_nonzero(d.qvel[:, [2, 3, 4]]) == 0


@pytest.mark.slow
def test_dog_mjx_obs_and_reward_factors_equal_dm_control(dog_rollout):
    """Position/velocity parts of the dog's observation and its non-contact reward factors equal
    dm_control's at MJX's states; touch, force and accelerometer readings depend on the contact
    model (converted vs suite) and are checked against CPU MuJoCo on the converted model instead."""
    env, states, actions = dog_rollout
    ref_env = dmc_ref.make_reference_env("dmc-dog-walk")
    ref_env.reset()
    layout = env.obs_layout
    kinematic = np.concatenate([np.arange(layout[k].start, layout[k].stop) for k in
                                ("joint_angles", "joint_velocites", "torso_pelvis_height", "z_projection",
                                 "torso_com_velocity", "actuator_state")])
    imu = layout["inertial_sensors"]
    velocity_sensors = np.arange(imu.start + 3, imu.stop)  # velocimeter, gyro (accelerometer first)
    index = np.concatenate([kinematic, velocity_sensors])
    for t in (1, N_STEPS):
        for i in range(N_ENVS):
            d = states[t].data
            want = dmc_ref.evaluate_at(ref_env, d.qpos[i], d.qvel[i], d.act[i], actions[t - 1][i])
            np.testing.assert_allclose(states[t].obs[i][index], want["obs"][index], **TOL, err_msg=f"step {t}")
            torso, pelvis, *upright = want["factors"][:5]
            forward = want["factors"][-1]
            info = {k: v[i] for k, v in states[t].info.items()}
            np.testing.assert_allclose([info["torso_height"], info["pelvis_height"], info["upright"], info["forward"]],
                                       [torso, pelvis, np.prod(upright), forward], **TOL)


@pytest.mark.slow
def test_dog_mjx_tracks_cpu_mujoco(dog_rollout):
    errors = _cpu_track(*dog_rollout)
    assert errors.max() < 1e-3, errors


@pytest.mark.slow
def test_action_repeat_sums_control_steps(humanoid_rollout):
    """TD-MPC's action repeat 2 (the wrapper): one step = two control steps, rewards summed,
    steps and truncation counted in control steps."""
    env, states, actions = humanoid_rollout
    repeat = action_repeat(mjx_env("dmc-humanoid-walk", episode_length=4), 2)
    s0 = jax.tree_util.tree_map(jnp.asarray, states[0])
    a = jnp.asarray(actions[0])
    once = env.step(env.step(s0, a), a)
    twice = repeat.step(s0, a)
    np.testing.assert_allclose(twice.data.qpos, once.data.qpos, atol=1e-6)
    np.testing.assert_allclose(twice.reward, env.step(s0, a).reward + once.reward, rtol=1e-6)
    assert twice.steps.tolist() == [2] * N_ENVS and not twice.truncated.any()
    assert repeat.step(twice, a).truncated.all()  # 4 control steps = episode_length


def test_action_repeat_keeps_the_wrapped_envs_reset_and_view():
    """The wrapper is an Env whose reset is the wrapped env's own compiled one and whose default
    view is the wrapped env's (DMC's tracking camera for Video-TADPoLe), not the base's."""
    from a2a_jax.envs.base import Env, State

    class Stub(Env):
        name, obs_dim, action_dim, max_path_length = "stub", 2, 1, 10

        def reset_one(self, key):
            z = jnp.zeros(())
            return State(data=None, obs=jnp.zeros(2), reward=z, success=z > 0, truncated=z > 0, nonfinite=z > 0,
                         steps=jnp.zeros((), jnp.int32), info={}, task_vars={})

        def step_one(self, state, action):
            return state.replace(obs=state.obs + action[0], reward=jnp.ones(()), steps=state.steps + 1)

        def render(self, state, config=None):
            return np.zeros((state.obs.shape[0], 1, 1, 3), np.uint8)

        def default_render_config(self):
            return "the stub's view"

    env = Stub()
    repeat = action_repeat(env, 3)
    assert isinstance(repeat, Env) and repeat.reset is env.reset
    assert repeat.default_render_config() == "the stub's view" and repeat.obs_dim == 2
    s = repeat.step(repeat.reset(jax.random.key(0), 2), jnp.full((2, 1), 0.5))
    assert s.reward.tolist() == [3.0, 3.0] and s.steps.tolist() == [3, 3] and s.obs.tolist() == [[1.5, 1.5]] * 2
