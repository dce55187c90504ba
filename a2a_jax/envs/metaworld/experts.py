"""Scripted MetaWorld v3 experts in JAX: the logic of ``metaworld.policies.Sawyer*V3Policy``.

Each expert maps observations ``(..., 39)`` to actions ``(..., 4)`` (xyz delta, grab effort),
batched over any leading dims, jit- and vmap-able; the policies' if/elif chains become
``jnp.where`` selections. Observation layout: hand xyz ``[0:3]``, gripper opening ``[3]``,
first object's xyz ``[4:7]`` (quaternion and a second object follow), the previous frame
``[18:36]``, goal xyz ``[36:39]`` (zeros when goal-hidden).

Differences from the reference, both deliberate:
- actions are clipped to the action box [-1, 1]^4 (metaworld's ``move`` only warns and
  ``env.step`` clips; the env sees the same action either way);
- arithmetic runs in the observation's dtype (float32 unless x64 is on) where metaworld uses
  float64, so a distance within float32 rounding of a branch threshold can pick the other side.

Goal-hidden observations carry a zero goal, and the reach, assembly, coffee-push, door-close
and soccer scripts read the goal: pass ``goal`` to :func:`expert_action` there. Measured with
the reference experts over 3 seeds: goal-hidden reach, assembly, coffee-push 0/3, door-close
2/3, soccer 3/3; goal-visible 3/3 on all five.
"""

from __future__ import annotations

from typing import Callable

import jax
import jax.numpy as jnp

OBS_DIM = 39


def move(from_xyz: jax.Array, to_xyz: jax.Array, p) -> jax.Array:
    """``p * (to - from)`` clipped to [-1, 1]; (..., 3), p scalar or (...)."""
    return jnp.clip(jnp.asarray(p)[..., None] * (to_xyz - from_xyz), -1.0, 1.0)


def _cases(*branches, default: jax.Array) -> jax.Array:
    """The value of the first ``(cond (...), value (..., k))`` whose cond holds, else default."""
    out = default
    for cond, value in reversed(branches):
        out = jnp.where(cond[..., None], value, out)
    return out


def _xy_dist(a: jax.Array, b: jax.Array) -> jax.Array:
    """Planar distance (...) of xyz points (..., 3)."""
    return jnp.linalg.norm(a[..., :2] - b[..., :2], axis=-1)


def _z_dist(a: jax.Array, b: jax.Array) -> jax.Array:
    """|a_z - b_z| (...) of xyz points (..., 3)."""
    return jnp.abs(a[..., 2] - b[..., 2])


def _with_z(xyz: jax.Array, z) -> jax.Array:
    """``xyz`` (..., 3) with its z replaced by ``z`` (scalar or (...))."""
    return xyz.at[..., 2].set(z)


def _hand(obs: jax.Array) -> jax.Array:
    """Observation slices (..., 3): hand, first object, goal."""
    return obs[..., 0:3]


def _obj(obs: jax.Array) -> jax.Array:
    return obs[..., 4:7]


def _goal(obs: jax.Array) -> jax.Array:
    return obs[..., 36:39]


def _action(obs: jax.Array, target: jax.Array, p, grab) -> jax.Array:
    """``[move(hand, target, p), grab]`` (..., 4) float32; grab scalar or (...)."""
    delta = move(_hand(obs), target, p)
    grab = jnp.broadcast_to(jnp.asarray(grab, delta.dtype), delta.shape[:-1])
    return jnp.concatenate([delta, grab[..., None]], axis=-1).astype(jnp.float32)


def assembly(obs: jax.Array) -> jax.Array:
    """Hover over the wrench, grab it, lift to the peg's height, carry it over, drop it on."""
    hand = _hand(obs)
    wrench = _obj(obs) + jnp.array([-0.02, 0.0, 0.0])
    peg = _goal(obs) + jnp.array([0.12, 0.0, 0.14])
    off_wrench = _xy_dist(hand, wrench) > 0.02
    target = _cases(
        (off_wrench, wrench + jnp.array([0.0, 0.0, 0.1])),
        (_xy_dist(hand, peg) <= 0.02, peg + jnp.array([0.0, 0.0, -0.2])),
        (_z_dist(hand, wrench) > 0.05, wrench + jnp.array([0.0, 0.0, 0.03])),
        (_z_dist(hand, peg) > 0.04, _with_z(hand, peg[..., 2])),
        default=peg,
    )
    grab = jnp.where(off_wrench | (_z_dist(hand, wrench) > 0.12), 0.0, 0.6)
    return _action(obs, target, 10.0, grab)


def dial_turn(obs: jax.Array) -> jax.Array:
    """Hover over the dial's edge at z 0.2, descend, sweep it round."""
    hand = _hand(obs)
    dial = _obj(obs) + jnp.array([0.05, 0.02, 0.09])
    target = _cases(
        (_xy_dist(hand, dial) > 0.02, _with_z(dial, 0.2)),
        (_z_dist(hand, dial) > 0.02, dial),
        default=dial + jnp.array([-0.05, 0.005, 0.0]),
    )
    return _action(obs, target, 10.0, 1.0)


def reach(obs: jax.Array) -> jax.Array:
    """Straight to the goal."""
    return _action(obs, _goal(obs), 5.0, 0.0)


def peg_unplug_side(obs: jax.Array) -> jax.Array:
    """Hover over the peg, descend to z 0.15, grip, pull along +x."""
    hand = _hand(obs)
    peg = _obj(obs) + jnp.array([-0.02, 0.0, 0.035])
    off_peg = _xy_dist(hand, peg) > 0.04
    target = _cases(
        (off_peg, peg + jnp.array([0.0, 0.0, 0.2])),
        (jnp.abs(hand[..., 2] - 0.15) > 0.02, _with_z(peg, 0.15)),
        default=hand + jnp.array([0.01, 0.0, 0.0]),
    )
    grab = jnp.where(off_peg | (_z_dist(hand, peg) > 0.15), -1.0, 0.1)
    return _action(obs, target, 25.0, grab)


def lever_pull(obs: jax.Array) -> jax.Array:
    """Get under the lever's end, rise to it, push it up and back."""
    hand = _hand(obs)
    lever = _obj(obs) + jnp.array([0.0, -0.055, 0.0])
    target = _cases(
        (_xy_dist(hand, lever) > 0.02, lever + jnp.array([0.0, 0.0, -0.1])),
        (_z_dist(hand, lever) > 0.02, lever),
        default=lever + jnp.array([0.0, 0.08, 0.02]),
    )
    return _action(obs, target, 25.0, 1.0)


def coffee_push(obs: jax.Array) -> jax.Array:
    """Hover over the mug, descend, grip, slide it to the goal's xy at z 0.1."""
    hand = _hand(obs)
    mug = _obj(obs) + jnp.array([0.01, 0.0, 0.05])
    off_mug = _xy_dist(hand, mug) > 0.06
    target = _cases(
        (off_mug, mug + jnp.array([0.0, 0.0, 0.2])),
        (_z_dist(hand, mug) > 0.02, mug),
        default=_with_z(_goal(obs), 0.1),
    )
    grab = jnp.where(off_mug | (_z_dist(hand, mug) > 0.1), -1.0, 0.5)
    return _action(obs, target, 10.0, grab)


def door_close(obs: jax.Array) -> jax.Array:
    """From the door's outer side: rise above the handle, come over it, descend, push to goal."""
    hand = _hand(obs)
    door = _obj(obs) + jnp.array([0.05, 0.12, 0.1])
    outside = hand[..., 0] > door[..., 0]
    target = _cases(
        (outside & (hand[..., 2] < door[..., 2] + 0.2), _with_z(hand, door[..., 2] + 0.25)),
        (outside, jnp.stack([door[..., 0] - 0.02, door[..., 1], hand[..., 2]], axis=-1)),
        (_z_dist(hand, door) > 0.04, door + jnp.array([-0.02, 0.0, 0.0])),
        default=_goal(obs),
    )
    return _action(obs, target, 25.0, 1.0)


def door_open(obs: jax.Array) -> jax.Array:
    """Hover in front of the handle, descend, pull it towards its centre."""
    hand = _hand(obs)
    door = _obj(obs) - jnp.array([0.05, 0.0, 0.0])
    target = _cases(
        (_xy_dist(hand, door) > 0.12, door + jnp.array([0.06, 0.02, 0.2])),
        (_z_dist(hand, door) > 0.04, door + jnp.array([0.06, 0.02, 0.0])),
        default=door,
    )
    return _action(obs, target, 25.0, 1.0)


def _window(obs: jax.Array, grip: jax.Array, hover: float, push: jax.Array) -> jax.Array:
    """Window scripts: hover ``hover`` over the grip point, descend, push by ``push``."""
    hand = _hand(obs)
    wndw = _obj(obs) + grip
    target = _cases(
        (_xy_dist(hand, wndw) > 0.04, wndw + jnp.array([0.0, 0.0, hover])),
        (_z_dist(hand, wndw) > 0.02, wndw),
        default=wndw + push,
    )
    return _action(obs, target, 25.0, 1.0)


def window_close(obs: jax.Array) -> jax.Array:
    """Slide the window along -x."""
    return _window(obs, jnp.array([0.03, -0.03, -0.08]), 0.25, jnp.array([-0.1, 0.0, 0.0]))


def window_open(obs: jax.Array) -> jax.Array:
    """Slide the window along +x."""
    return _window(obs, jnp.array([-0.03, -0.03, -0.08]), 0.3, jnp.array([0.1, 0.0, 0.0]))


def drawer_close(obs: jax.Array) -> jax.Array:
    """From beyond the drawer: rise, come over its front, descend, push it shut."""
    hand = _hand(obs)
    drwr = _obj(obs) + jnp.array([0.0, 0.0, -0.02])
    beyond = hand[..., 1] > drwr[..., 1]
    target = _cases(
        (beyond & (hand[..., 2] < drwr[..., 2] + 0.23), _with_z(hand, drwr[..., 2] + 0.5)),
        (beyond, drwr + jnp.array([0.0, -0.075, 0.23])),
        (_z_dist(hand, drwr) > 0.04, drwr + jnp.array([0.0, -0.075, 0.0])),
        default=drwr,
    )
    return _action(obs, target, 25.0, 1.0)


def drawer_open(obs: jax.Array) -> jax.Array:
    """Hover over the handle, descend (gain 4), pull hard behind it (gain 50), gripper open."""
    hand = _hand(obs)
    drwr = _obj(obs) + jnp.array([0.0, 0.0, -0.02])
    off_xy = _xy_dist(hand, drwr) > 0.06
    off_z = _z_dist(hand, drwr) > 0.04
    target = _cases(
        (off_xy, drwr + jnp.array([0.0, 0.0, 0.3])),
        (off_z, drwr),
        default=drwr + jnp.array([0.0, -0.06, 0.0]),
    )
    return _action(obs, target, jnp.where(off_xy | off_z, 4.0, 50.0), -1.0)


def soccer(obs: jax.Array) -> jax.Array:
    """Get behind the ball on the side facing the goal (along x if off by > 5 cm), then kick."""
    hand = _hand(obs)
    ball = _obj(obs) + jnp.array([0.0, 0.0, 0.03])
    to_goal_x = ball[..., 0] - _goal(obs)[..., 0]
    offset = _cases(
        (to_goal_x < -0.05, jnp.array([-0.03, 0.0, 0.0])),
        (to_goal_x > 0.05, jnp.array([0.03, 0.0, 0.0])),
        default=jnp.array([0.0, -0.03, 0.0]),
    )
    desired_z = jnp.where(_xy_dist(hand, ball) < 0.02, 0.1, 0.03)
    push = _with_z(ball + offset, desired_z)
    target = jnp.where((jnp.linalg.norm(hand - push, axis=-1) > 0.01)[..., None], push, ball)
    return _action(obs, target, 25.0, 1.0)


def button_press(obs: jax.Array) -> jax.Array:
    """Line up with the button in x and z (``np.isclose``, atol 0.02), then push along +y."""
    hand = _hand(obs)
    button = _obj(obs) + jnp.array([0.0, 0.0, -0.07])
    close = jnp.abs(hand - button) <= 0.02 + 1e-5 * jnp.abs(button)  # np.isclose(hand, button)
    aligned = close[..., 0] & close[..., 2]
    y = jnp.where(aligned, button[..., 1] + 0.02, hand[..., 1] - 0.1)
    return _action(obs, button.at[..., 1].set(y), 25.0, 0.0)


EXPERTS: dict[str, Callable[[jax.Array], jax.Array]] = {
    "assembly": assembly,
    "dial-turn": dial_turn,
    "reach": reach,
    "peg-unplug-side": peg_unplug_side,
    "lever-pull": lever_pull,
    "coffee-push": coffee_push,
    "door-close": door_close,
    "door-open": door_open,
    "window-close": window_close,
    "window-open": window_open,
    "drawer-close": drawer_close,
    "drawer-open": drawer_open,
    "soccer": soccer,
    "button-press": button_press,
}


def expert_action(task: str, obs: jax.Array, goal: jax.Array | None = None) -> jax.Array:
    """The scripted expert's action (..., 4) float32 for observations ``obs`` (..., 39).

    ``goal`` (..., 3), if given, replaces the observation's goal slot first (needed for
    goal-hidden observations of the tasks whose script reads the goal). ``task`` is static.
    """
    if task not in EXPERTS:
        raise KeyError(f"no scripted expert for task {task!r}; valid tasks: {sorted(EXPERTS)}")
    obs = jnp.asarray(obs)
    if obs.ndim == 0 or obs.shape[-1] != OBS_DIM:
        raise ValueError(f"obs must have shape (..., {OBS_DIM}), got {obs.shape}")
    if not jnp.issubdtype(obs.dtype, jnp.floating):
        obs = obs.astype(jnp.float32)
    if goal is not None:
        obs = obs.at[..., 36:39].set(goal)
    return EXPERTS[task](obs)


def noisy_expert(
    task: str,
    key: jax.Array,
    obs: jax.Array,
    p_expert: float = 0.3,
    goal: jax.Array | None = None,
) -> jax.Array:
    """Per observation: the expert action with probability ``p_expert``, else U[-1, 1]^4.

    obs (..., 39) -> actions (..., 4) float32; independent draws per leading index.
    """
    action = expert_action(task, obs, goal)
    k_pick, k_unif = jax.random.split(key)
    pick = jax.random.bernoulli(k_pick, p_expert, action.shape[:-1])
    uniform = jax.random.uniform(k_unif, action.shape, jnp.float32, -1.0, 1.0)
    return jnp.where(pick[..., None], action, uniform)
