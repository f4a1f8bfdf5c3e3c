"""The arm as the preview draws it, read from the robot description's URDF with yourdfpy (and trimesh for
mesh visuals).

`ArmGeometry` is the link tree: for every link its parent joint (origin, axis, which of the five model
joints drives it) and its visuals. `local_poses(joints, gripper)` gives each link's transform relative to
its parent for many poses at once, which is what the viewer's scene tree and animation take. Model joint
angles are the URDF's joint angles in degrees (docs/robot.md), so the drawn arm is the URDF's arm.

The URDF's fingers are fixed links; as a visual cue only, they slide toward each other as the gripper
angle goes from open to closed.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from robot_description import RobotModel

FINGER_CLOSED_FRACTION = 0.4  # closed fingers sit at this fraction of their open offset from the centre
DEFAULT_RGBA = (0.7, 0.7, 0.7, 1.0)


@dataclass(frozen=True)
class Visual:
    kind: str  # "box", "cylinder", "sphere", "mesh"
    origin: np.ndarray  # 4x4, metres, in the link frame
    rgba: tuple[float, float, float, float]
    size: tuple[float, ...] = ()  # box (x, y, z); cylinder (radius, length); sphere (radius,)
    vertices: np.ndarray | None = None  # mesh, metres
    faces: np.ndarray | None = None


@dataclass(frozen=True)
class Link:
    name: str
    parent: str | None  # None for the root
    origin: np.ndarray  # 4x4 parent-joint origin in the parent link's frame (metres)
    axis: np.ndarray  # (3,) unit axis of the parent joint; zero for fixed joints
    joint_index: int | None  # which of the model's joints turns it (None: fixed)
    finger_side: float  # +1/-1 for a gripper finger (slides along its origin), 0 otherwise
    visuals: tuple[Visual, ...]


@dataclass(frozen=True)
class ArmGeometry:
    links: tuple[Link, ...]  # parents before children
    tool_link: str

    @property
    def root(self) -> str:
        return self.links[0].name

    def path_of(self, name: str) -> str:
        """The link's node path in the viewer's scene tree (nested like the URDF's link tree)."""
        by_name = {link.name: link for link in self.links}
        parts = []
        link = by_name[name]
        while link is not None:
            parts.append(link.name)
            link = by_name.get(link.parent) if link.parent else None
        return "/".join(reversed(parts))

    def local_poses(self, joints_deg: np.ndarray, gripper_closure: np.ndarray) -> dict[str, np.ndarray]:
        """Each link relative to its parent, (N,4,4) metres, for joints (N,5) deg and closure (N,) in 0..1."""
        q = np.radians(np.asarray(joints_deg, dtype=np.float64).reshape(-1, 5))
        closure = np.clip(np.asarray(gripper_closure, dtype=np.float64).reshape(-1), 0.0, 1.0)
        n = len(q)
        poses = {}
        for link in self.links:
            T = np.broadcast_to(link.origin, (n, 4, 4)).copy()
            if link.joint_index is not None:
                T[:, :3, :3] = link.origin[:3, :3] @ _rotations(link.axis, q[:, link.joint_index])
            if link.finger_side:
                scale = 1.0 - (1.0 - FINGER_CLOSED_FRACTION) * closure
                T[:, :3, 3] = link.origin[:3, 3] * scale[:, None]
            poses[link.name] = T
        return poses

    def world_poses(self, joints_deg: np.ndarray, gripper_closure: np.ndarray) -> dict[str, np.ndarray]:
        """Each link in the base frame, (N,4,4) metres."""
        local = self.local_poses(joints_deg, gripper_closure)
        world: dict[str, np.ndarray] = {}
        for link in self.links:
            world[link.name] = local[link.name] if link.parent is None else world[link.parent] @ local[link.name]
        return world


def gripper_closure(model: RobotModel, gripper_deg) -> np.ndarray:
    """0 at the open angle, 1 at the closed angle (clipped)."""
    g = model.gripper
    span = g.closed_deg - g.open_deg
    return np.clip((np.asarray(gripper_deg, dtype=np.float64) - g.open_deg) / span, 0.0, 1.0)


def quaternions(R: np.ndarray) -> np.ndarray:
    """(N,3,3) rotations to (N,4) unit quaternions w, x, y, z, each sign chosen to follow the previous one
    (so that slerp between keyframes takes the short way)."""
    R = np.asarray(R, dtype=np.float64).reshape(-1, 3, 3)
    out = np.empty((len(R), 4))
    for k, m in enumerate(R):
        out[k] = _quat(m)
        if k and out[k] @ out[k - 1] < 0:
            out[k] = -out[k]
    return out


def _quat(m: np.ndarray) -> np.ndarray:
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    if tr > 0:
        s = 2.0 * np.sqrt(tr + 1.0)
        q = [0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * np.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = [(m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s]
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * np.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = [(m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s]
    else:
        s = 2.0 * np.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = [(m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s]
    q = np.asarray(q)
    return q / np.linalg.norm(q)


def _rotations(axis: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """Rodrigues: (N,3,3) rotations by `angles` (rad) about a unit axis."""
    x, y, z = axis
    K = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    s, c = np.sin(angles)[:, None, None], np.cos(angles)[:, None, None]
    return np.eye(3) + s * K + (1.0 - c) * (K @ K)


@lru_cache(maxsize=4)
def _load(urdf_path: str, joint_names: tuple[str, ...], tool_link: str) -> ArmGeometry:
    import yourdfpy

    urdf = yourdfpy.URDF.load(urdf_path, build_scene_graph=False, load_meshes=False,
                              build_collision_scene_graph=False, load_collision_meshes=False)
    materials = {name: m.color.rgba for name, m in urdf._material_map.items() if m.color is not None}
    parent_joint = {j.child: j for j in urdf.robot.joints}
    children: dict[str, list[str]] = {}
    for j in urdf.robot.joints:
        children.setdefault(j.parent, []).append(j.child)
    links_by_name = {link.name: link for link in urdf.robot.links}
    roots = [link.name for link in urdf.robot.links if link.name not in parent_joint]
    if len(roots) != 1:
        raise ValueError(f"{urdf_path}: expected one root link, found {roots}")
    order = roots
    for name in order:  # breadth first: parents before children
        order.extend(children.get(name, []))
    links = []
    for name in order:
        joint = parent_joint.get(name)
        origin = np.eye(4) if joint is None or joint.origin is None else np.asarray(joint.origin, dtype=np.float64)
        moving = joint is not None and joint.type in ("revolute", "continuous")
        finger = joint is not None and joint.type == "fixed" and "finger" in name
        links.append(Link(
            name=name, parent=None if joint is None else joint.parent, origin=origin,
            axis=np.asarray(joint.axis if moving else (0.0, 0.0, 0.0), dtype=np.float64),
            joint_index=joint_names.index(joint.name) if moving else None,
            finger_side=float(np.sign(origin[1, 3])) if finger else 0.0,
            visuals=tuple(_visuals(links_by_name[name], materials, Path(urdf_path).parent)),
        ))
    return ArmGeometry(tuple(links), tool_link)


def arm_geometry(model: RobotModel) -> ArmGeometry:
    """The arm of the robot description, loaded once per URDF."""
    return _load(str(model.urdf_path), tuple(j.name for j in model.joints), model.tool_link)


def _visuals(link, materials: dict, base_dir: Path):
    for v in link.visuals:
        origin = np.eye(4) if v.origin is None else np.asarray(v.origin, dtype=np.float64)
        rgba = DEFAULT_RGBA
        if v.material is not None:
            if v.material.color is not None:
                rgba = v.material.color.rgba
            elif v.material.name in materials:
                rgba = materials[v.material.name]
        rgba = tuple(float(c) for c in rgba)
        g = v.geometry
        if g.box is not None:
            yield Visual("box", origin, rgba, tuple(float(s) for s in g.box.size))
        elif g.cylinder is not None:
            yield Visual("cylinder", origin, rgba, (float(g.cylinder.radius), float(g.cylinder.length)))
        elif g.sphere is not None:
            yield Visual("sphere", origin, rgba, (float(g.sphere.radius),))
        elif g.mesh is not None:
            yield _mesh_visual(g.mesh, origin, rgba, base_dir)


def _mesh_visual(mesh, origin, rgba, base_dir: Path) -> Visual:
    import trimesh

    filename = mesh.filename
    for prefix in ("package://", "file://"):
        if filename.startswith(prefix):
            filename = filename[len(prefix):]
    path = Path(filename) if Path(filename).is_absolute() else base_dir / filename
    loaded = trimesh.load(str(path), force="mesh")
    vertices = np.asarray(loaded.vertices, dtype=np.float64)
    if mesh.scale is not None:
        vertices = vertices * np.asarray(mesh.scale, dtype=np.float64)
    return Visual("mesh", origin, rgba, vertices=vertices, faces=np.asarray(loaded.faces, dtype=np.int64))
