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
* MJX's ``max_contact_points`` cap bounds the contact slots (``max_geom_pairs`` is off);
* solver iterations are set to MJX-suited values.

Geom ids are unchanged, so names, ids and ``qpos`` layouts match the reference simulator.
"""

from __future__ import annotations

import dataclasses
import pathlib

import mujoco
import numpy as np

from ports.metaworld_ref import WELD_DATA

_CYL, _CAP, _BOX, _MESH = (mujoco.mjtGeom.mjGEOM_CYLINDER, mujoco.mjtGeom.mjGEOM_CAPSULE,
                           mujoco.mjtGeom.mjGEOM_BOX, mujoco.mjtGeom.mjGEOM_MESH)
# Which size entries a margin adds to: a contact is active, and pushes back, from ``margin``
# away, as if the geom were that much bigger (radii; a box's half sizes, up to its corners).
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


def convert(xml_path: str | pathlib.Path, options: ConvertOptions = ConvertOptions()
            ) -> tuple[mujoco.MjModel, dict]:
    """Returns ``(mjx_ready_model, report)``; ``report`` lists what changed, per geom."""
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
        name = _geom_name(original, g)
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
    if options.physics_only:
        _strip_visual_meshes(spec, original)
    for name in ("max_geom_pairs", "max_contact_points"):
        spec.add_numeric(name=name, data=[float(getattr(options, name))])
    spec.option.iterations = options.solver_iterations
    spec.option.ls_iterations = options.ls_iterations

    model = spec.compile()
    _check_same_tree(original, model)
    # Collision-geometry edits must not change dynamics through inertia-from-geoms.
    for field in ("body_mass", "body_inertia", "body_ipos", "body_iquat"):
        getattr(model, field)[:] = getattr(original, field)
    data = mujoco.MjData(model)
    mujoco.mj_setConst(model, data)
    reset_mocap_welds(model)  # after mj_setConst, which recomputes weld poses from qpos0
    return model, report


def _geom_name(model: mujoco.MjModel, g: int) -> str:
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


def reset_mocap_welds(model: mujoco.MjModel) -> None:
    """What every metaworld env does at construction: weld the hand to the mocap body with an
    identity relative pose (``SawyerMocapBase.reset_mocap_welds``)."""
    for i in range(model.neq):
        if model.eq_type[i] == mujoco.mjtEq.mjEQ_WELD:
            model.eq_data[i, : len(WELD_DATA)] = WELD_DATA


def _check_same_tree(a: mujoco.MjModel, b: mujoco.MjModel) -> None:
    for field in ("nbody", "ngeom", "nsite", "njnt", "nq", "nv", "nu", "nmocap", "ncam"):
        if getattr(a, field) != getattr(b, field):
            raise RuntimeError(f"conversion changed {field}: {getattr(a, field)} -> {getattr(b, field)}")
    for g in range(a.ngeom):
        if a.geom(g).name != b.geom(g).name or a.geom_bodyid[g] != b.geom_bodyid[g]:
            raise RuntimeError(f"conversion reordered geom {g} ({a.geom(g).name!r})")


def set_camera(model: mujoco.MjModel, name: str, pos) -> None:
    """Moves camera ``name`` (metaworld v3 idiom, see metaworld issue #559)."""
    model.cam_pos[model.camera(name).id] = np.asarray(pos, dtype=np.float64)
