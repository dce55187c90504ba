"""The reference MetaWorld v3 package (PyPI ``metaworld==3.1.1``) on mujoco 3.17.

metaworld 3.1.1 pins mujoco 3.3.0; on 3.17 its ``reset_mocap_welds`` writes 11 values into
``eq_data`` rows that grew to ``mjNEQDATA == 12`` fields. :func:`patch_metaworld` makes it
write the 11 it means (anchor 3, relative pose 7, torque scale 1) and keep the new field.
"""

from __future__ import annotations

import functools

import numpy as np

# metaworld's mocap weld: anchor (3), relative pose (pos 3, quat 4), torque scale (1).
WELD_DATA = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 5.0])


def reset_mocap_welds(model) -> None:
    """What every metaworld env does at construction: weld the hand to the mocap body with an
    identity relative pose (``SawyerMocapBase.reset_mocap_welds``), writing the 11 values it means."""
    import mujoco

    for i in range(model.neq):
        if model.eq_type[i] == mujoco.mjtEq.mjEQ_WELD:
            model.eq_data[i, : len(WELD_DATA)] = WELD_DATA


@functools.cache
def patch_metaworld():
    """Imports metaworld with the mujoco>=3.17 eq_data fix applied; returns the module."""
    import metaworld
    from metaworld import sawyer_xyz_env

    def patched(self) -> None:
        if self.model.nmocap > 0 and self.model.eq_data is not None:
            reset_mocap_welds(self.model)

    sawyer_xyz_env.SawyerMocapBase.reset_mocap_welds = patched
    return metaworld


def make_reference_env(task: str, seed: int = 0, randomize: bool = True, **kwargs):
    """The goal-hidden v3 env of ``task`` (our name, e.g. ``"door-open"``), as the paper used.

    ``randomize`` re-draws object/goal positions at every ``reset()`` (as MetaWorld's
    evaluation does across episodes); otherwise the positions drawn at construction stay.
    """
    patch_metaworld()
    from metaworld.env_dict import ALL_V3_ENVIRONMENTS_GOAL_HIDDEN

    key = f"{task}-v3-goal-hidden"
    if key not in ALL_V3_ENVIRONMENTS_GOAL_HIDDEN:
        raise KeyError(f"metaworld has no task {task!r} (looked for {key!r})")
    env = ALL_V3_ENVIRONMENTS_GOAL_HIDDEN[key](seed=seed, **kwargs)
    env._freeze_rand_vec = not randomize
    return env


def reference_policy(task: str):
    """metaworld's scripted policy for ``task``: ``policy.get_action(obs) -> (4,)``."""
    patch_metaworld()
    from metaworld import policies

    return policies.ENV_POLICY_MAP[f"{task}-v3"]()


def reference_expert_action(env, policy, obs: np.ndarray) -> np.ndarray:
    """metaworld's scripted ``policy`` action in the goal-hidden ``env``, clipped to [-1, 1]; the
    policy is shown the true goal (obs[36:39]), since some scripts read it."""
    policy_obs = obs.copy()
    policy_obs[36:39] = env._target_pos
    return np.clip(policy.get_action(policy_obs), -1, 1)


def simulate_model(env, model):
    """Makes reference ``env`` simulate ``model`` (an MJX conversion: same ids, qpos layout)."""
    import mujoco

    env.model, env.data = model, mujoco.MjData(model)
    return env


def original_model(task: str):
    """The MjModel metaworld steps for ``task`` (its MJCF with the mocap welds its reset sets)."""
    import mujoco

    env = make_reference_env(task, randomize=False)
    model = mujoco.MjModel.from_xml_path(str(env.model_name))
    reset_mocap_welds(model)
    return model


def task_constants(task: str, attrs: tuple[str, ...] = ()) -> dict:
    """The reference env's constants for ``task``: hand/mocap bounds, reset space, init
    config, frame skip, action scale, max path length, plus the named extra attributes."""
    env = make_reference_env(task, randomize=False)
    out = {
        "xml": str(env.model_name),
        "hand_init_pos": np.asarray(env.hand_init_pos, np.float64),
        "hand_low": np.asarray(env.hand_low), "hand_high": np.asarray(env.hand_high),
        "mocap_low": np.asarray(env.mocap_low), "mocap_high": np.asarray(env.mocap_high),
        "rand_low": np.asarray(env._random_reset_space.low),
        "rand_high": np.asarray(env._random_reset_space.high),
        "hand_space_low": np.asarray(env._HAND_SPACE.low),
        "hand_space_high": np.asarray(env._HAND_SPACE.high),
        "frame_skip": int(env.frame_skip), "action_scale": float(env.action_scale),
        "max_path_length": int(env.max_path_length), "target_radius": float(env.TARGET_RADIUS),
        "init_config": {k: np.asarray(v) for k, v in env.init_config.items()},
    }
    for name in attrs:
        if not hasattr(env, name):
            raise AttributeError(f"metaworld env {task!r} has no attribute {name!r}")
        value = getattr(env, name)
        out[name] = np.asarray(value) if isinstance(value, (np.ndarray, list, tuple)) else value
    return out


def reset_workspace(task: str, n_resets: int = 64) -> dict:
    """Where the reference env's reset can put things: the mocap's clip box (``mocap_low``,
    ``mocap_high``, (3,)) and fixed orientation (``mocap_quat``, (4,)); over ``n_resets``
    seeded resets, each body's ``body_pos`` range (``body_pos_low``, ``body_pos_high``,
    (nbody, 3)) and whether its ``body_quat`` changes (``body_turns``, (nbody,) bool)."""
    env = make_reference_env(task, seed=0, randomize=True)
    env.seeded_rand_vec = True  # positions from the env's seeded RNG, not numpy's global one
    pos, quat = [], []
    for _ in range(n_resets):
        env.reset()
        pos.append(env.model.body_pos.copy())
        quat.append(env.model.body_quat.copy())
    pos, quat = np.stack(pos), np.stack(quat)
    return {"mocap_low": np.asarray(env.mocap_low, np.float64), "mocap_high": np.asarray(env.mocap_high, np.float64),
            "mocap_quat": env.data.mocap_quat[0].copy(),
            "body_pos_low": pos.min(0), "body_pos_high": pos.max(0),
            "body_turns": np.ptp(quat, axis=0).max(-1) > 0}


def reference_state(env) -> dict:
    """Physics state of a reference env: ``qpos``, ``qvel``, mocap, and the model fields
    metaworld edits at reset (``body_pos``, ``site_pos``)."""
    return {"qpos": env.data.qpos.copy(), "qvel": env.data.qvel.copy(),
            "mocap_pos": env.data.mocap_pos.copy(), "mocap_quat": env.data.mocap_quat.copy(),
            "ctrl": env.data.ctrl.copy(), "body_pos": env.model.body_pos.copy(),
            "site_pos": env.model.site_pos.copy()}


def load_exact_state(env, exact: np.ndarray, body_pos: np.ndarray, site_pos: np.ndarray) -> None:
    """Writes a float64 ``mjSTATE_INTEGRATION`` vector (qpos, qvel, warmstart, ctrl, mocap, ...)
    and the model's ``body_pos`` / ``site_pos`` into ``env``, as :func:`load_state` does."""
    import mujoco

    env.model.body_pos[:], env.model.site_pos[:] = body_pos, site_pos
    mujoco.mj_setState(env.model, env.data, np.asarray(exact, np.float64), mujoco.mjtState.mjSTATE_INTEGRATION)
    mujoco.mj_forward(env.model, env.data)
    env._prev_obs = env._get_curr_obs_combined_no_goal()


def load_state(env, state: dict) -> None:
    """Writes a :func:`reference_state` dict into ``env``, runs ``mj_forward`` and makes it the
    previous frame of the next observation, as a reset would."""
    import mujoco

    env.model.body_pos[:], env.model.site_pos[:] = state["body_pos"], state["site_pos"]
    for field in ("qpos", "qvel", "mocap_pos", "mocap_quat", "ctrl"):
        getattr(env.data, field)[:] = state[field]
    mujoco.mj_forward(env.model, env.data)
    env._prev_obs = env._get_curr_obs_combined_no_goal()
