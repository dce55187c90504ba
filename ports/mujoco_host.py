"""Batched C MuJoCo on the host: many envs of one model stepped by MuJoCo's own C engine, in
float64, as the reference packages (metaworld, dm_control) step them.

An env's physics state travels as its full float64 ``mjSTATE_INTEGRATION`` vector (qpos, qvel,
act, warmstart, ctrl, mocap, ...; :func:`mujoco.mj_getState`), so a state restored from it steps
bit for bit as the MjData it came from. Callers may also hand float32 copies of the state's
components (``views``: MetaWorld's ``qpos``, ``qvel``, ``ctrl``, ``mocap_pos``, ``mocap_quat``;
DMC's add ``act``) and per-env ``body_pos`` / ``site_pos``: an entry that differs from the
float32 rounding of the exact value was written by the caller and replaces it; the others keep
their float64 value.

A non-finite state is passed through unstepped (MuJoCo itself would warn and reset it), so
the env above sees it and freezes that env. Work is split over ``threads`` (MjModel, MjData)
slots (MuJoCo releases the GIL while it steps).
"""

from __future__ import annotations

import concurrent.futures
import copy
import os

import mujoco
import numpy as np

SPEC = mujoco.mjtState.mjSTATE_INTEGRATION
# mjSTATE_INTEGRATION's components in the order mj_getState lays them out (bit order)
_COMPONENTS = [(bit, name) for bit, name in ((mujoco.mjtState.mjSTATE_TIME, "time"), (mujoco.mjtState.mjSTATE_QPOS, "qpos"),
               (mujoco.mjtState.mjSTATE_QVEL, "qvel"), (mujoco.mjtState.mjSTATE_ACT, "act"),
               (mujoco.mjtState.mjSTATE_WARMSTART, "warmstart"), (mujoco.mjtState.mjSTATE_CTRL, "ctrl"),
               (mujoco.mjtState.mjSTATE_QFRC_APPLIED, "qfrc_applied"),
               (mujoco.mjtState.mjSTATE_XFRC_APPLIED, "xfrc_applied"), (mujoco.mjtState.mjSTATE_EQ_ACTIVE, "eq_active"),
               (mujoco.mjtState.mjSTATE_MOCAP_POS, "mocap_pos"), (mujoco.mjtState.mjSTATE_MOCAP_QUAT, "mocap_quat"),
               (mujoco.mjtState.mjSTATE_USERDATA, "userdata"), (mujoco.mjtState.mjSTATE_PLUGIN, "plugin"))
               if int(bit) & int(SPEC)]
VIEWS = ("qpos", "qvel", "ctrl", "mocap_pos", "mocap_quat")  # MetaWorld's float32 copies a caller may edit
DERIVED = ("xpos", "xquat", "xmat", "site_xpos", "geom_xpos", "geom_xmat", "pad_force")  # MetaWorld's reads
MATRICES = ("xmat", "geom_xmat")  # returned as (n, 3, 3)


def state_layout(model: mujoco.MjModel) -> dict[str, slice]:
    """Where each component sits in the ``mjSTATE_INTEGRATION`` vector of ``model``."""
    out, start = {}, 0
    for bit, name in _COMPONENTS:
        size = mujoco.mj_stateSize(model, bit)
        out[name] = slice(start, start + size)
        start += size
    if start != mujoco.mj_stateSize(model, SPEC):
        raise RuntimeError(f"mjSTATE_INTEGRATION layout: {start} != {mujoco.mj_stateSize(model, SPEC)}")
    return out


def merge(exact: np.ndarray, given: np.ndarray) -> np.ndarray:
    """``exact`` (float64) where ``given`` (float32) equals its float32 rounding, else ``given``."""
    return np.where(exact.astype(np.float32) == given, exact, given.astype(np.float64))


class HostPhysics:
    """The C engine for one model. Ops (each for N envs at once, numpy in and out):

    * ``simulate``: set ``ctrl``, take ``n`` ``mj_step`` (positions left as the last step's
      forward pass computed them, as after ``do_simulation``);
    * ``act``: move mocap 0 by ``direction * action_scale`` (the product in float32, the sum and
      the clip to the mocap box in float64, as ``set_xyz_action`` on a float32 action) with
      ``mocap_quat`` ``quat``, then ``simulate``, then ``mj_forward`` (one
      MetaWorld env step);
    * ``hold_mocap``: ``n`` times: mocap 0 at ``mocap`` (float64), ``simulate(frames)`` (the hand reset);
    * ``legacy_step``: set ``ctrl``, ``n`` ``mj_step``, then ``mj_step1`` (one dm_control control
      step, ``Physics.step`` with ``legacy_step``: position and velocity stages at the new state,
      acceleration-stage sensors of the last physics step);
    * ``forward``: ``mj_forward`` (``actuation=False``: with actuation disabled, as dm_control's
      ``after_reset``); ``kinematics``: ``mj_kinematics`` + ``mj_comPos``.

    ``views`` are the float32 copies a caller may edit (components of the state), ``derived``
    the data fields read back after each op (``pad_force``: the finger pads' contact forces).
    """

    def __init__(self, model: mujoco.MjModel, threads: int = 0, pad_geoms: tuple[int, int] | None = None,
                 views: tuple[str, ...] = VIEWS, derived: tuple[str, ...] = DERIVED):
        self.model = model
        self.views, self.derived = tuple(views), tuple(derived)
        self.nstate = mujoco.mj_stateSize(model, SPEC)
        self.layout = state_layout(model)
        self.body_pos0, self.site_pos0 = model.body_pos.copy(), model.site_pos.copy()
        self.pad_geoms = pad_geoms  # (left, right) pad geom ids: record their contact forces per geom
        threads = threads or os.cpu_count() or 1
        models = [copy.deepcopy(model) for _ in range(threads)]
        self.slots = [(m, mujoco.MjData(m)) for m in models]
        # per slot: views of its MjData's fields (stable while the MjData lives), read after each op
        self._fields = {id(d): {k: self._field(d, k) for k in self.views + self.derived if k != "pad_force"}
                        for _, d in self.slots}
        self.pool = concurrent.futures.ThreadPoolExecutor(threads) if threads > 1 else None
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
        self.initial = self._read(data)
        self.shapes = {k: v.shape for k, v in self.initial.items()}  # per env

    # ---- one env ----
    def _read(self, data: mujoco.MjData) -> dict[str, np.ndarray]:
        state = np.empty(self.nstate)
        mujoco.mj_getState(self.model, data, state, SPEC)
        return {"exact": state, **{k: np.array(self._field(data, k)) for k in self.views + self.derived}}

    def _field(self, data: mujoco.MjData, name: str) -> np.ndarray:
        """A view of ``data``'s field ``name`` (matrices (n, 3, 3)), or the pads' contact forces."""
        if name == "pad_force":
            return self._pad_force(data)
        value = getattr(data, name)
        return value.reshape(-1, 3, 3) if name in MATRICES else value

    def _pad_force(self, data) -> np.ndarray:
        """(2, ngeom): normal force of each pad's contacts with each geom (zeros untracked)."""
        force = np.zeros((2, self.model.ngeom))
        if self.pad_geoms is None or data.ncon == 0:
            return force
        contact = data.contact
        geom, addr = np.asarray(contact.geom), np.asarray(contact.efc_address)
        normal = data.efc_force[addr]
        for side, pad in enumerate(self.pad_geoms):
            for col in (0, 1):
                hit = geom[:, col] == pad
                np.add.at(force[side], geom[hit, 1 - col], normal[hit])
        return force

    # ---- batched ----
    def run(self, op: str, inputs: dict[str, np.ndarray], n: int = 0, frames: int = 0, ctrl=None, mocap=None,
            quat=None, action_scale: float = 0.0, mocap_box=None, actuation: bool = True) -> dict[str, np.ndarray]:
        """``inputs`` (per env): ``exact`` (N, nstate) float64, the float32 ``views`` (N, ...),
        optional ``body_pos`` / ``site_pos`` (N, ...) float32 model edits, ``ctrl`` (N, nu) for
        ``simulate`` / ``act`` / ``legacy_step``, ``direction`` (N, 3) for ``act``. The op's
        constants: ``n`` steps, ``frames``, ``ctrl`` / ``mocap`` (3,) / ``quat`` (4,) of
        ``hold_mocap``, ``quat``, ``action_scale`` and ``mocap_box`` ((3,), (3,)) of ``act``,
        ``actuation`` of ``forward``. Returns ``exact`` (N, nstate) and the ``views`` and
        ``derived`` (N, ...), float64."""
        lay = self.layout
        state = inputs["exact"].copy()
        for name in self.views:
            cur = state[:, lay[name]]
            state[:, lay[name]] = merge(cur, inputs[name].reshape(cur.shape))
        if op in ("simulate", "act", "legacy_step"):
            state[:, lay["ctrl"]] = inputs["ctrl"]
        if op == "act":
            low, high = mocap_box
            # metaworld scales a float32 action in float32 (numpy's rule for array * Python float)
            delta = inputs["direction"].astype(np.float32) * np.float32(action_scale)
            pos = state[:, lay["mocap_pos"]][:, :3] + delta
            state[:, lay["mocap_pos"].start:lay["mocap_pos"].start + 3] = np.clip(pos, low, high)
            state[:, lay["mocap_quat"].start:lay["mocap_quat"].start + 4] = quat
        edits = {k: merge(np.broadcast_to(base, inputs[k].shape), inputs[k])
                 for k, base in (("body_pos", self.body_pos0), ("site_pos", self.site_pos0)) if k in inputs}
        N = state.shape[0]
        out = {k: np.empty((N,) + shape) for k, shape in self.shapes.items()}
        finite = np.isfinite(state).all(axis=1)

        def one(model, data, i):
            for k, v in edits.items():
                getattr(model, k)[:] = v[i]
            mujoco.mj_setState(model, data, state[i], SPEC)
            if not finite[i]:
                pass  # a blown-up env stays as it is (MuJoCo would reset it with a warning)
            elif op == "hold_mocap":
                for _ in range(n):
                    data.mocap_pos[0], data.mocap_quat[0], data.ctrl[:] = mocap, quat, ctrl
                    mujoco.mj_step(model, data, frames)
            elif op in ("simulate", "act", "legacy_step"):
                mujoco.mj_step(model, data, n)
                if op == "act":
                    mujoco.mj_forward(model, data)
                elif op == "legacy_step":
                    mujoco.mj_step1(model, data)
            elif op == "forward":
                flags = model.opt.disableflags
                if not actuation:
                    model.opt.disableflags = flags | mujoco.mjtDisableBit.mjDSBL_ACTUATION
                try:
                    mujoco.mj_forward(model, data)
                finally:
                    model.opt.disableflags = flags
            elif op == "kinematics":
                mujoco.mj_kinematics(model, data)
                mujoco.mj_comPos(model, data)
            else:
                raise ValueError(f"unknown op {op!r}")
            mujoco.mj_getState(model, data, out["exact"][i], SPEC)
            for k, view in self._fields[id(data)].items():
                out[k][i] = view
            if "pad_force" in self.derived:
                out["pad_force"][i] = self._pad_force(data)

        self._map(N, one)
        return out

    def contacts(self, qpos: np.ndarray) -> np.ndarray:
        """(N,) int32: contacts MuJoCo's collision finds with the model at rest in pose ``qpos``
        (N, nq) float32 (entries equal to the float32 rounding of ``qpos0`` keep its float64
        value), after ``mj_fwdPosition`` as in a forward pass (dm_control's ``data.ncon``)."""
        rest = self.initial["exact"]
        poses = merge(np.broadcast_to(rest[self.layout["qpos"]], qpos.shape), qpos)
        out = np.zeros(len(poses), np.int32)

        def one(model, data, i):
            mujoco.mj_setState(model, data, rest, SPEC)
            data.qpos[:] = poses[i]
            mujoco.mj_fwdPosition(model, data)
            out[i] = data.ncon

        self._map(len(poses), one)
        return out

    def _map(self, n: int, fn) -> None:
        """``fn(model, data, i)`` for every env ``i < n``, the envs split over the slots."""
        def work(slot, rows):
            for i in rows:
                fn(*slot, i)

        if self.pool is None or n < 2:
            work(self.slots[0], range(n))
        else:
            list(self.pool.map(work, self.slots, np.array_split(np.arange(n), len(self.slots))))
