"""Converts metaworld's MJCF models into MJX-ready ``mujoco.MjModel``s, by code.

MJX (JAX backend, mujoco-mjx 3.17) refuses cylinder-box / cylinder-mesh collisions and
box-mesh margins, and the Sawyer arm's collision meshes (up to 6,693 vertices) dominate its
step time. The conversion keeps the kinematic tree, joints, actuators, sites, cameras,
visual geoms and every body's inertia exactly as metaworld ships them, and edits only the
*collision* side:

* colliding cylinders become capsules of the same extent (boxes when squat);
* colliding meshes with more than ``max_mesh_vertices`` vertices become their bounding box;
* margins and gaps become 0, and a sphere, capsule or box with a margin grows by it instead
  (its contacts then start and push back where the margin's did). The fingers' 1 mm margin
  shapes the grip. Measured with metaworld's peg-unplug-side expert, 30 episodes, 150 steps:
  CPU MuJoCo, original model 28/30; margins zeroed 22/30; fingers grown 27/30. Keeping the
  margins instead (MJX has them, except against meshes) gave MJX 17/30 from initial states
  where CPU MuJoCo with the same model had 26/30: MJX's box-box contacts near the margin
  flicker on and off;
* robot-robot and robot-floor pairs are excluded (the arm is mocap-driven; the table is in
  between), leaving gripper-object, arm-object, object-object and object-scene pairs;
* given the reset's workspace (``ports.metaworld_ref.reset_workspace``), geom pairs that can
  never come within ``cull_clearance`` of touching are dropped (:func:`distant_pairs`): a
  jointed object's geoms against the scene over its whole joint range and reset box, and the
  gripper against whatever lies outside the mocap box grown by the gripper's reach. A body pair
  with some pairs dropped is excluded and its other pairs become explicit ``<pair>``s with the
  contact parameters MuJoCo would mix for them;
* MJX's ``max_contact_points`` cap bounds the contact slots (``max_geom_pairs`` is off);
* solver iterations are set to MJX-suited values.

Geom ids are unchanged, so names, ids and ``qpos`` layouts match the reference simulator
(unnamed geoms in an explicit pair get the name ``a2a_geom<id>``).
"""

from __future__ import annotations

import collections
import dataclasses
import itertools
import pathlib

import mujoco
import numpy as np

from ports.metaworld_ref import reset_mocap_welds
from ports.mjx_convert import candidate_pairs, check_same_tree

_CYL, _CAP, _BOX, _MESH = (mujoco.mjtGeom.mjGEOM_CYLINDER, mujoco.mjtGeom.mjGEOM_CAPSULE,
                           mujoco.mjtGeom.mjGEOM_BOX, mujoco.mjtGeom.mjGEOM_MESH)
# Which size entries a margin adds to: a contact is active, and pushes back, from ``margin``
# away, as if the geom were that much bigger (radii; a box's half sizes, up to its corners).
_PAIR_GEOM_PREFIX = "a2a_geom"  # name given to an unnamed geom that an explicit pair needs
_GROWN_BY_MARGIN = {mujoco.mjtGeom.mjGEOM_SPHERE: np.array([1.0, 0.0, 0.0]),
                    _CAP: np.array([1.0, 0.0, 0.0]), _BOX: np.ones(3)}


@dataclasses.dataclass(frozen=True)
class ConvertOptions:
    max_mesh_vertices: int = 64  # larger colliding meshes -> bounding box
    solver_iterations: int = 10
    ls_iterations: int = 10
    exclude_robot_self: bool = True
    exclude_robot_floor: bool = True
    # MJX broad/narrow phase caps (mujoco_playground's idiom): per collision-function group
    # keep the `max_geom_pairs` closest geom pairs (-1: all), per condim the deepest contacts.
    # The broad-phase cap ranks pairs by bounding-sphere distance, so the table and walls (radii
    # of 0.5 m and more) fill its slots and crowd out the gripper's real contacts: with 8, the
    # experts of door-close, dial-turn, button-press and assembly failed on every seed (their
    # hands passed through the objects). Only the contact-point cap is kept by default.
    max_geom_pairs: int = -1
    max_contact_points: int = 32
    # Physics-only model for MJX: visual mesh geoms become massless dots and their meshes are
    # dropped (MJX carries every mesh's convex data through each call). The host renderer uses
    # the model converted with ``physics_only=False``; both share ids and qpos layout.
    physics_only: bool = True
    # Geom pairs never closer than this (m) anywhere the workspace allows are dropped (< 0: keep
    # all); only when ``convert`` is given the workspace.
    cull_clearance: float = 0.01
    joint_grid: int = 33  # joint values per joint in the reachability sweep


def robot_bodies(model: mujoco.MjModel, hand_body: str = "hand") -> list[int]:
    """Ids of the Sawyer's bodies: the subtree under the world child that holds ``hand``."""
    root = model.body(hand_body).id
    while model.body_parentid[root] != 0:
        root = model.body_parentid[root]
    return [b for b in range(model.nbody) if _is_descendant(model, b, root)]


def _is_descendant(model: mujoco.MjModel, body: int, root: int) -> bool:
    while body != 0:
        if body == root:
            return True
        body = model.body_parentid[body]
    return False


def _colliding(model: mujoco.MjModel, g: int) -> bool:
    return bool(model.geom_contype[g] or model.geom_conaffinity[g])


def _box_of_mesh(model: mujoco.MjModel, g: int) -> tuple[np.ndarray, np.ndarray]:
    """Body-frame (pos, half sizes) of mesh geom ``g``'s bounding box (geom frame aligned)."""
    center, half = model.geom_aabb[g, :3], model.geom_aabb[g, 3:]
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, model.geom_quat[g])
    return model.geom_pos[g] + rot.reshape(3, 3) @ center, half


def convert(xml_path: str | pathlib.Path, options: ConvertOptions = ConvertOptions(),
            workspace: dict | None = None) -> tuple[mujoco.MjModel, dict]:
    """Returns ``(mjx_ready_model, report)``; ``report`` lists what changed, per geom.
    ``workspace`` (``ports.metaworld_ref.reset_workspace``) enables dropping distant pairs."""
    original = mujoco.MjModel.from_xml_path(str(xml_path))
    spec = mujoco.MjSpec.from_file(str(xml_path))
    geoms = spec.geoms
    if len(geoms) != original.ngeom:
        raise RuntimeError(f"{xml_path}: spec has {len(geoms)} geoms, model {original.ngeom}")
    report: dict = {"cylinder->capsule": [], "cylinder->box": [], "mesh->box": [],
                    "margin->size": [], "margin->0": []}
    for g, geom in enumerate(geoms):
        if not _colliding(original, g):
            continue
        name = geom_name(original, g)
        pos, quat, size = original.geom_pos[g], original.geom_quat[g], original.geom_size[g]
        gtype = original.geom_type[g]
        if gtype == _CYL:
            radius, half = size[0], size[1]
            geom.fromto = np.full(6, np.nan)
            if half >= 2 * radius:
                geom.type, geom.size = _CAP, [radius, half - radius, 0.0]
                report["cylinder->capsule"].append(name)
            else:
                geom.type, geom.size = _BOX, [radius, radius, half]
                report["cylinder->box"].append(name)
            geom.pos, geom.quat = pos, quat
        elif gtype == _MESH and original.mesh_vertnum[original.geom_dataid[g]] > options.max_mesh_vertices:
            box_pos, half = _box_of_mesh(original, g)
            geom.type, geom.meshname, geom.size = _BOX, "", half
            geom.pos, geom.quat = box_pos, quat
            report["mesh->box"].append(name)
        margin = original.geom_margin[g] - original.geom_gap[g]
        if margin:
            if geom.type in _GROWN_BY_MARGIN:
                geom.size = np.asarray(geom.size) + margin * _GROWN_BY_MARGIN[geom.type]
                report["margin->size"].append(name)
            else:
                report["margin->0"].append(name)
        geom.margin, geom.gap = 0.0, 0.0

    robot = robot_bodies(original)
    names = [original.body(b).name for b in robot]
    n_exclude = 0
    if options.exclude_robot_self:
        for i, a in enumerate(names):
            for b in names[i + 1:]:
                spec.add_exclude(bodyname1=a, bodyname2=b)
                n_exclude += 1
    if options.exclude_robot_floor:
        for a in names:
            spec.add_exclude(bodyname1="world", bodyname2=a)
            n_exclude += 1
    report["excluded_body_pairs"] = n_exclude
    if workspace is not None and options.cull_clearance >= 0:
        uncut = spec.copy().compile()  # this conversion without the culling
        culled = distant_pairs(uncut, workspace, options.cull_clearance, options.joint_grid)
        report["culled_pairs"] = len(culled)
        report["explicit_pairs"] = _drop_pairs(spec, uncut, culled)
    if options.physics_only:
        _strip_visual_meshes(spec, original)
    for name in ("max_geom_pairs", "max_contact_points"):
        spec.add_numeric(name=name, data=[float(getattr(options, name))])
    spec.option.iterations = options.solver_iterations
    spec.option.ls_iterations = options.ls_iterations

    model = spec.compile()
    check_same_tree(original, model, _PAIR_GEOM_PREFIX)
    # Collision-geometry edits must not change dynamics through inertia-from-geoms.
    for field in ("body_mass", "body_inertia", "body_ipos", "body_iquat"):
        getattr(model, field)[:] = getattr(original, field)
    data = mujoco.MjData(model)
    mujoco.mj_setConst(model, data)
    reset_mocap_welds(model)  # after mj_setConst, which recomputes weld poses from qpos0
    return model, report


def _pairs_by_bodies(model: mujoco.MjModel) -> dict[tuple[int, int], list[tuple[int, int]]]:
    """:func:`candidate_pairs` grouped by their (lower, higher) body ids."""
    out = collections.defaultdict(list)
    for g1, g2 in candidate_pairs(model):
        out[tuple(sorted((int(model.geom_bodyid[g1]), int(model.geom_bodyid[g2]))))].append((g1, g2))
    return out


def _joints_above(model: mujoco.MjModel, body: int) -> set[int]:
    joints = set()
    while body:
        joints.update(range(model.body_jntadr[body], model.body_jntadr[body] + model.body_jntnum[body]))
        body = model.body_parentid[body]
    return joints


def _ancestors(model: mujoco.MjModel, body: int) -> set[int]:
    """``body`` and every body above it, the world excluded."""
    out = set()
    while body:
        out.add(body)
        body = model.body_parentid[body]
    return out


def _reset_shift(model: mujoco.MjModel, workspace: dict, bodies: set[int]) -> float:
    """Upper bound (m) on how far the reset moves anything under ``bodies``: per reset-moved body,
    its ``body_pos`` box (grown by 5% + 1 mm for the sampling) at its farthest corner from the
    model's position; inf if one of them turns."""
    low, high = workspace["body_pos_low"], workspace["body_pos_high"]
    shift = 0.0
    for b in bodies:
        if workspace["body_turns"][b]:
            return np.inf
        extent = high[b] - low[b]
        if extent.max() <= 0:
            continue
        grow = np.where(extent > 0, 0.05 * extent + 1e-3, 0.0)
        corners = np.array(list(itertools.product(*zip(low[b] - grow, high[b] + grow))))
        shift += float(np.linalg.norm(corners - model.body_pos[b], axis=1).max())
    return shift


def _joint_grid(model: mujoco.MjModel, joints: list[int], n: int, overshoot: float = 0.5
                ) -> list[np.ndarray] | None:
    """Values swept per joint (slide and hinge): a limited joint's range widened by ``overshoot``
    of its span each side (limits are soft: metaworld's expert pushes button-press's button 2.3
    cm past its 6 cm range, onto the box behind it), else a hinge's full turn; None if a joint
    is free, ball or an unlimited slide."""
    grids = []
    for j in joints:
        if model.jnt_limited[j]:
            low, high = model.jnt_range[j]
            widen = overshoot * (high - low)
            grids.append(np.linspace(low - widen, high + widen, n))
        elif model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE:
            grids.append(np.linspace(-np.pi, np.pi, n))
        else:
            return None
    return grids


def _joint_configs(model: mujoco.MjModel, joints: list[int], grids):
    """Yields ``mj_kinematics``'d data at every combination of the ``joints``' grid values (the
    other joints at ``qpos0``); one ``MjData`` is reused."""
    data = mujoco.MjData(model)
    for values in itertools.product(*grids):
        data.qpos[:] = model.qpos0
        for j, v in zip(joints, values):
            data.qpos[model.jnt_qposadr[j]] = v
        mujoco.mj_kinematics(model, data)
        yield data


def _sweep(model: mujoco.MjModel, joints: list[int], grids, measure) -> float:
    """Runs ``measure(data) -> (value, geoms)`` at every joint-value combination
    (:func:`_joint_configs`); returns a lower bound of the value between grid points: its minimum
    less half a grid step times each joint's lever (1 for a slide; for a hinge, how far the
    ``geoms``' bounding spheres reach from its axis)."""
    best, lever = np.inf, np.zeros(len(joints))
    for data in _joint_configs(model, joints, grids):
        value, geoms = measure(data)
        best = min(best, value)
        for k, j in enumerate(joints):
            if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE:
                reach = np.linalg.norm(data.geom_xpos[geoms] - data.xanchor[j], axis=-1) + model.geom_rbound[geoms]
                lever[k] = max(lever[k], float(reach.max()))
            else:
                lever[k] = 1.0
    steps = [g[1] - g[0] if len(g) > 1 else 0.0 for g in grids]
    return best - sum(0.5 * s * arm for s, arm in zip(steps, lever))


def _geom_box(model: mujoco.MjModel, data: mujoco.MjData, g: int) -> tuple[np.ndarray, np.ndarray]:
    """World axis-aligned box (low, high) around geom ``g``; a plane's is unbounded in-plane."""
    rot = data.geom_xmat[g].reshape(3, 3)
    if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE:
        normal = np.abs(rot[:, 2]) > 1 - 1e-9
        return (np.where(normal, data.geom_xpos[g], -np.inf), np.where(normal, data.geom_xpos[g], np.inf))
    center = data.geom_xpos[g] + rot @ model.geom_aabb[g, :3]
    half = np.abs(rot) @ model.geom_aabb[g, 3:]
    return center - half, center + half


def _gripper_box(model: mujoco.MjModel, workspace: dict, gripper: set[int], n_grid: int, lag: float = 0.05):
    """World box the gripper's colliding geoms stay in: the hand held at the mocap's orientation
    (``workspace["mocap_quat"]``) anywhere in the mocap's clip box, the fingers anywhere in their
    range (swept), grown by ``lag`` for the weld's give."""
    hand = model.body("hand").id
    geoms = [g for g in range(model.ngeom) if model.geom_bodyid[g] in gripper and _colliding(model, g)]
    target = np.zeros(9)
    mujoco.mju_quat2Mat(target, np.asarray(workspace["mocap_quat"], np.float64) / np.linalg.norm(workspace["mocap_quat"]))
    target = target.reshape(3, 3)
    joints = sorted({j for j in range(model.njnt)  # the fingers': what moves relative to the hand
                     if model.jnt_bodyid[j] in gripper and model.body_weldid[model.jnt_bodyid[j]] != model.body_weldid[hand]})
    low, high = np.full(3, np.inf), np.full(3, -np.inf)
    for data in _joint_configs(model, joints, _joint_grid(model, joints, n_grid)):
        hand_rot = data.xmat[hand].reshape(3, 3)
        for g in geoms:  # the geom's box around the hand, with the hand at the target orientation
            rel_rot = hand_rot.T @ data.geom_xmat[g].reshape(3, 3)
            center = target @ (hand_rot.T @ (data.geom_xpos[g] - data.xpos[hand]) + rel_rot @ model.geom_aabb[g, :3])
            half = np.abs(target @ rel_rot) @ model.geom_aabb[g, 3:]
            low, high = np.minimum(low, center - half), np.maximum(high, center + half)
    return workspace["mocap_low"] + low - lag, workspace["mocap_high"] + high + lag


def distant_pairs(model: mujoco.MjModel, workspace: dict, clearance: float, n_grid: int = 33
                  ) -> set[tuple[int, int]]:
    """The candidate geom pairs (:func:`candidate_pairs`) that stay more than ``clearance`` (m)
    apart wherever the workspace allows:

    * two non-robot geoms whose relative pose depends on at most two slide/hinge joints (no
      free or ball joint between them): their distance, swept over those joints' ranges, less
      the grid's and the reset's (box of each reset-moved body above one but not both) slack;
    * a gripper geom (on ``hand``, a body under it or one welded to it) and a non-robot geom as
      above: the geom's swept box, grown by the reset's slack, misses the gripper's box
      (:func:`_gripper_box`).

    The other arm links and free objects keep all their pairs."""
    robot = set(robot_bodies(model))
    hand = model.body("hand").id
    gripper = {b for b in robot  # the hand, what hangs from it and what is welded to it
               if hand in _ancestors(model, b) or model.body_weldid[b] == model.body_weldid[hand]}
    grip_low, grip_high = _gripper_box(model, workspace, gripper, n_grid)
    moved = {b for b in range(model.nbody) if workspace["body_turns"][b]
             or (workspace["body_pos_high"][b] - workspace["body_pos_low"][b]).max() > 0}
    far = set()
    for (b1, b2), pairs in _pairs_by_bodies(model).items():
        if (b1 in robot) and (b2 in robot):
            continue
        if (b1 in robot) or (b2 in robot):
            r, o = (b1, b2) if b1 in robot else (b2, b1)
            if r not in gripper:
                continue
            joints = sorted(_joints_above(model, o))
            shift = _reset_shift(model, workspace, _ancestors(model, o) & moved)
        else:
            joints = sorted(_joints_above(model, b1) ^ _joints_above(model, b2))
            shift = _reset_shift(model, workspace, (_ancestors(model, b1) ^ _ancestors(model, b2)) & moved)
        grids = _joint_grid(model, joints, n_grid) if len(joints) <= 2 else None
        if grids is None or not np.isfinite(shift):
            continue
        for g1, g2 in pairs:
            if (b1 in robot) or (b2 in robot):
                g = g2 if model.geom_bodyid[g1] in robot else g1

                def gap(data, g=g):  # how far the geom's box is outside the gripper's
                    low, high = _geom_box(model, data, g)
                    return float(np.linalg.norm(np.maximum(0.0, np.maximum(low - grip_high, grip_low - high)))), [g]
            else:
                def gap(data, g1=g1, g2=g2):
                    return mujoco.mj_geomDistance(model, data, g1, g2, 10.0, None), [g1, g2]
            if _sweep(model, joints, grids, gap) - shift > clearance:
                far.add((g1, g2))
    return far


def mixed_contact_params(model: mujoco.MjModel, g1: int, g2: int) -> dict:
    """The contact parameters MuJoCo gives a contact between geoms ``g1`` and ``g2`` that no
    ``<pair>`` names: the higher priority geom's condim, friction, solref, solimp, else condim
    and friction maxima and solref/solimp mixed by ``solmix``; margin and gap maxima."""
    p1, p2 = model.geom_priority[g1], model.geom_priority[g2]
    if p1 != p2:
        g = g1 if p1 > p2 else g2
        condim, friction = int(model.geom_condim[g]), model.geom_friction[g]
        solref, solimp = model.geom_solref[g], model.geom_solimp[g]
    else:
        condim = int(max(model.geom_condim[g1], model.geom_condim[g2]))
        friction = np.maximum(model.geom_friction[g1], model.geom_friction[g2])
        s1, s2 = model.geom_solmix[g1], model.geom_solmix[g2]
        eps = mujoco.mjMINVAL
        mix = 0.5 if (s1 < eps and s2 < eps) else 0.0 if s1 < eps else 1.0 if s2 < eps else s1 / (s1 + s2)
        r1, r2 = model.geom_solref[g1], model.geom_solref[g2]
        standard = r1[0] > 0 and r2[0] > 0
        solref = mix * r1 + (1 - mix) * r2 if standard else np.minimum(r1, r2)
        solimp = mix * model.geom_solimp[g1] + (1 - mix) * model.geom_solimp[g2]
    return {"condim": condim, "friction": friction[[0, 0, 1, 2, 2]], "solref": solref, "solimp": solimp,
            "margin": float(max(model.geom_margin[g1], model.geom_margin[g2])),
            "gap": float(max(model.geom_gap[g1], model.geom_gap[g2]))}


def _drop_pairs(spec: mujoco.MjSpec, model: mujoco.MjModel, drop: set[tuple[int, int]]) -> int:
    """Excludes every body pair with a pair in ``drop`` and re-adds its other candidate pairs
    as explicit ``<pair>``s with MuJoCo's mixed parameters; returns how many were re-added."""
    n_explicit = 0
    for (b1, b2), pairs in _pairs_by_bodies(model).items():
        if not drop.intersection(pairs):
            continue
        spec.add_exclude(bodyname1=model.body(b1).name, bodyname2=model.body(b2).name)
        for g1, g2 in pairs:
            if (g1, g2) in drop:
                continue
            for g in (g1, g2):
                if not spec.geoms[g].name:
                    spec.geoms[g].name = f"{_PAIR_GEOM_PREFIX}{g}"
            spec.add_pair(geomname1=spec.geoms[g1].name, geomname2=spec.geoms[g2].name,
                          **mixed_contact_params(model, g1, g2))
            n_explicit += 1
    return n_explicit


def geom_name(model: mujoco.MjModel, g: int) -> str:
    """The name ``convert``'s report gives geom ``g``: its own, else ``geom<g>@<body>``."""
    return model.geom(g).name or f"geom{g}@{model.body(model.geom_bodyid[g]).name}"


def _strip_visual_meshes(spec: mujoco.MjSpec, original: mujoco.MjModel) -> None:
    used = set()
    for g, geom in enumerate(spec.geoms):
        if geom.type != _MESH:
            continue
        if _colliding(original, g):
            used.add(geom.meshname)
        else:
            # keep the compiled mesh frame (MuJoCo moves a mesh geom to the mesh's centroid
            # and principal axes), so the dot's xpos/xmat equal the reference's (obs read them)
            geom.type, geom.meshname, geom.size = mujoco.mjtGeom.mjGEOM_SPHERE, "", [1e-3, 0, 0]
            geom.pos, geom.quat = original.geom_pos[g], original.geom_quat[g]
            geom.alt.type = mujoco.mjtOrientation.mjORIENTATION_QUAT  # else an euler= wins
    for mesh in list(spec.meshes):
        if mesh.name not in used:
            spec.delete(mesh)
