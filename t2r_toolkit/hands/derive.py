"""What a bare hand model says about itself: palm, fingers, thumb, fingertips, palm frame, mount and scale.

Everything is derived from the kinematic tree and the forward kinematics at the rest pose (zero
joint angles clipped into the limits), never from link names:

- the **palm** is the first link below the root where two or more moving branches start (dummy
  roots like ``world`` and fixed or jointed wrist links above it are skipped); the **base body** is
  the highest link fixed to it that carries geometry;
- a **finger** is a chain of moving links ending at a *distal link*: a moving link below which
  nothing moves. Two fingers in one subtree are two fingers; the fixed leaf links below a distal
  link are its tip candidates, and all of them are reported;
- the **fingertip** is the far end of the distal link's geometry (and that of the links fixed to
  it) along the finger; an existing leaf link there is used, else a new tip link is made;
- the **thumb** is the finger whose direction opposes the others' (the least aligned with them);
  the others are ordered index..little from the thumb's side;
- the **palm frame** (x out of the palm, y towards the thumb for a right hand or the little
  finger for a left one, z towards the fingers) follows from the finger bases and tips;
- **scale** is the robot's finger length (base to tip) over the human's (MCP to tip) and the
  **mount** puts the robot's finger bases where the scaled human knuckles are.

Each guess carries a note saying what it rests on and how sure it is.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np

from t2r_toolkit.hands.urdf import MOVABLE

FINGER_NAMES = ("thumb", "index", "middle", "ring", "little")
HUMAN_TIP = {"thumb": 4, "index": 8, "middle": 12, "ring": 16, "little": 20}
HUMAN_MCP = {"thumb": 1, "index": 5, "middle": 9, "ring": 13, "little": 17}
HUMAN_REGION = {"thumb": "T1", "index": "T2", "middle": "T3", "ring": "T4", "little": "T5"}
TIP_LINK_MATCH_M = 0.004
"""[m] an existing leaf link this close to the geometric tip is used as the fingertip frame."""


@dataclass(frozen=True)
class Tree:
    """The URDF link tree: child link -> (parent link, joint name, joint type)."""

    root: str
    parent: dict[str, tuple[str, str, str]]
    children: dict[str, list[str]]

    @classmethod
    def of(cls, robot) -> Tree:
        parent = {j.child: (j.parent, j.name, j.type) for j in robot.joints}
        children: dict[str, list[str]] = {}
        for j in robot.joints:
            children.setdefault(j.parent, []).append(j.child)
        roots = [link.name for link in robot.links if link.name not in parent]
        if len(roots) != 1:
            from t2r_toolkit.errors import T2RError

            raise T2RError(f"the URDF must have exactly one root link, it has {len(roots)}: {', '.join(roots)}")
        return cls(roots[0], parent, children)

    def moves(self, link: str) -> bool:
        """Whether a movable joint lies below ``link``."""
        return any(self.parent[c][2] in MOVABLE or self.moves(c) for c in self.children.get(link, []))

    def subtree(self, link: str) -> list[str]:
        out, stack = [], [link]
        while stack:
            x = stack.pop()
            out.append(x)
            stack.extend(self.children.get(x, []))
        return out

    def fixed_group(self, link: str) -> list[str]:
        """``link`` and every link fixed to it (up and down the tree)."""
        top = link
        while top in self.parent and self.parent[top][2] not in MOVABLE:
            top = self.parent[top][0]
        out, stack = [], [top]
        while stack:
            x = stack.pop()
            out.append(x)
            stack.extend(c for c in self.children.get(x, []) if self.parent[c][2] not in MOVABLE)
        return out

    def chain(self, link: str, stop: str) -> list[str]:
        """Links from below ``stop`` down to ``link``."""
        out = []
        while link != stop and link in self.parent:
            out.append(link)
            link = self.parent[link][0]
        return out[::-1]


@dataclass
class Finger:
    name: str
    distal: str
    links: list[str]
    """The finger's links from its first moving link to the distal link."""
    base_point: np.ndarray
    """World position of the finger's first joint at rest [m]."""
    tip_point: np.ndarray
    """World position of the fingertip at rest [m]."""
    tip_link: str | None
    """An existing leaf link at the tip (used as the keypoint frame), else None (a tip link is made)."""
    tip_source: str
    tip_candidates: list[str] = field(default_factory=list)
    """Every fixed leaf link below the distal link."""


@dataclass
class Derived:
    base: str
    palm: str
    palm_links: list[str]
    fingers: list[Finger]
    R_world_palm: np.ndarray
    """Columns: the palm frame's x (out of the palm), y, z (towards the fingers) in the world at rest."""
    wrist_world: np.ndarray
    """Where the human wrist (operator frame origin) maps to, world at rest [m]."""
    palm_edge_world: np.ndarray
    """The palm's wrist-side edge under the knuckles, world at rest [m]: the wrist, unless the hand is smaller than
    the human's (then the wrist lies further back, see `_mount`)."""
    scale: float
    T_wrist_base: np.ndarray
    """4x4 pose of the base body in the human wrist (operator) frame."""
    notes: list[str] = field(default_factory=list)
    """What was guessed, from what, and how sure."""


def derive(robot, model: mujoco.MjModel, points: dict[str, np.ndarray], *, side: str,
           human_keypoints: np.ndarray) -> Derived:
    """Analyse the hand. ``model``: the URDF compiled by MuJoCo with every link a body; ``points``: link ->
    (N, 3) world points of its geometry at rest; ``human_keypoints``: (21, 3) human rest keypoints in the
    operator frame [m]."""
    tree = Tree.of(robot)
    notes: list[str] = []
    data = mujoco.MjData(model)
    _rest(model, data)

    palm = tree.root
    skipped = []
    while True:
        branches = [c for c in tree.children.get(palm, []) if tree.parent[c][2] in MOVABLE or tree.moves(c)]
        if len(branches) != 1:
            break
        skipped.append(palm)
        palm = branches[0]
    group = tree.fixed_group(palm)
    with_geometry = [x for x in _top_down(tree, group) if len(points.get(x, ())) > 0]
    base = with_geometry[0] if with_geometry else palm
    if skipped:
        notes.append(f"palm: {palm!r} (where the moving branches start; skipped {', '.join(skipped)} above it)")
    notes.append(f"base body: {base!r} (the highest link fixed to the palm that has geometry)")

    fingers = _fingers(tree, model, data, points, palm, group, notes)
    if not fingers:
        from t2r_toolkit.errors import T2RError

        raise T2RError("found no finger: no chain of movable joints below the palm")
    R, ordered = _name_fingers(fingers, side, notes)
    _check_flexion(model, ordered, R, side, notes)
    palm_points = [points[x] for x in group if len(points.get(x, ()))]
    wrist, scale, edge = _mount(ordered, R, human_keypoints, np.concatenate(palm_points) if palm_points else None,
                                notes)
    T_world_base = _body_pose(model, data, base)
    T_world_wrist = np.eye(4)
    T_world_wrist[:3, :3], T_world_wrist[:3, 3] = R, wrist
    T_wrist_base = np.linalg.inv(T_world_wrist) @ T_world_base
    return Derived(base=base, palm=palm, palm_links=group, fingers=ordered, R_world_palm=R, wrist_world=wrist,
                   palm_edge_world=edge, scale=scale, T_wrist_base=T_wrist_base, notes=notes)


def _rest(model: mujoco.MjModel, data: mujoco.MjData) -> None:
    q = np.zeros(model.nq)
    limited = model.jnt_limited.astype(bool)
    for j in range(model.njnt):
        if int(model.jnt_type[j]) in (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE)) and limited[j]:
            q[model.jnt_qposadr[j]] = np.clip(0.0, *model.jnt_range[j])
    data.qpos[:] = q
    mujoco.mj_kinematics(model, data)


def _body_pose(model: mujoco.MjModel, data: mujoco.MjData, name: str) -> np.ndarray:
    T = np.eye(4)
    b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)
    if b < 0:  # a link MuJoCo merged into the world (a root named "world")
        return T
    T[:3, :3], T[:3, 3] = data.xmat[b].reshape(3, 3), data.xpos[b]
    return T


def _top_down(tree: Tree, links: list[str]) -> list[str]:
    depth = {x: len(tree.chain(x, tree.root)) for x in links}
    return sorted(links, key=lambda x: depth[x])


def _fingers(tree, model, data, points, palm, group, notes) -> list[Finger]:
    group_set = set(group)
    distal = [x for x in tree.subtree(palm) if x not in group_set and tree.parent[x][2] in MOVABLE
              and not tree.moves(x)]
    chains = {d: [x for x in tree.chain(d, palm) if x not in group_set] for d in distal}
    out = []
    for d in distal:
        links = chains[d]
        shared = {x for other, c in chains.items() if other != d for x in c}
        own = [x for x in links if x not in shared] or links  # two fingers on one subtree: where they part
        first = next((x for x in own if tree.parent[x][2] in MOVABLE), own[0])
        base_point = _joint_anchor(model, data, tree.parent[first][1], first)
        attached = tree.fixed_group(d)
        leaves = [x for x in attached if x != d and not tree.children.get(x)]
        geometry = [points[x] for x in attached if len(points.get(x, ()))]
        origin = _body_pose(model, data, d)[:3, 3]
        prev = _body_pose(model, data, links[-2])[:3, 3] if len(links) > 1 else base_point
        direction = origin - base_point if np.linalg.norm(origin - base_point) > 1e-6 else origin - prev
        direction = direction / max(np.linalg.norm(direction), 1e-9)
        leaf_points = {x: _body_pose(model, data, x)[:3, 3] for x in leaves}
        if geometry:
            pts = np.concatenate(geometry)
            proj = pts @ direction
            far = pts[proj >= proj.max() - 0.002].mean(axis=0)
            source = "the far end of its geometry"
            # a leaf link further out than the geometry (a tip frame past a short collision) wins
            beyond = [x for x, p in leaf_points.items() if p @ direction > proj.max() + 0.002]
            if beyond:
                far = leaf_points[max(beyond, key=lambda x: leaf_points[x] @ direction)]
                source = "a tip link beyond its geometry"
        elif leaf_points:
            far = max(leaf_points.values(), key=lambda p: p @ direction)
            source = "its tip link (it has no geometry)"
        else:
            length = np.linalg.norm(origin - prev) if len(links) > 1 else 0.02
            far = origin + direction * 0.8 * max(length, 0.01)
            source = "extrapolated along the last bone (no geometry, no tip link): unsure"
        tip_link = next((x for x, p in leaf_points.items() if np.linalg.norm(p - far) < TIP_LINK_MATCH_M), None)
        out.append(Finger(name="", distal=d, links=links, base_point=base_point, tip_point=far, tip_link=tip_link,
                          tip_source=source, tip_candidates=leaves))
    return out


def _joint_anchor(model, data, joint: str, link: str) -> np.ndarray:
    j = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, joint)
    if j >= 0:
        return data.xanchor[j].copy()
    return _body_pose(model, data, link)[:3, 3]


def _unit(v: np.ndarray) -> np.ndarray:
    return v / max(np.linalg.norm(v), 1e-12)


def _name_fingers(fingers: list[Finger], side: str, notes: list[str]) -> tuple[np.ndarray, list[Finger]]:
    dirs = np.array([_unit(f.tip_point - f.base_point) for f in fingers])
    n = len(fingers)
    if n == 1:
        fingers[0].name = "index"
        notes.append("fingers: one finger, called 'index' (unsure)")
        z = dirs[0]
        y = _unit(np.cross(z, [0, 0, 1.0]) if abs(z[2]) < 0.9 else np.cross(z, [1.0, 0, 0]))
        return np.column_stack([np.cross(y, z), y, z]), fingers
    align = np.array([np.mean([dirs[i] @ dirs[k] for k in range(n) if k != i]) for i in range(n)])
    order = np.argsort(align)
    thumb = int(order[0])
    margin = float(np.degrees(np.arccos(np.clip(align[order[0]], -1, 1)) - np.arccos(np.clip(align[order[1]], -1, 1))))
    others = [i for i in range(n) if i != thumb]
    z = _unit(np.mean(dirs[others], axis=0))
    centre = np.mean([fingers[i].base_point for i in others], axis=0)
    thumb_mid = 0.5 * (fingers[thumb].base_point + fingers[thumb].tip_point)  # the thumb lies on the index's side
    towards_thumb = thumb_mid - centre
    lateral = towards_thumb - z * (towards_thumb @ z)
    if len(others) >= 2:  # the line through the other fingers' bases, oriented towards the thumb
        bases = np.array([fingers[i].base_point for i in others]) - centre
        bases -= np.outer(bases @ z, z)
        _, _, vt = np.linalg.svd(bases)
        axis = vt[0]
        lateral = axis if axis @ lateral >= 0 else -axis
    y_thumb = _unit(lateral)
    y = y_thumb if side == "right" else -y_thumb
    x = _unit(np.cross(y, z))
    y = np.cross(z, x)
    sure = "sure" if margin > 15 else "unsure"
    notes.append(f"thumb: the chain ending at {fingers[thumb].distal!r} ({sure}: its direction is "
                 f"{np.degrees(np.arccos(np.clip(align[thumb], -1, 1))):.0f} deg from the others', the next "
                 f"{margin:.0f} deg less)")
    fingers[thumb].name = "thumb"
    rest = sorted(others, key=lambda i: -(fingers[i].base_point - centre) @ y_thumb)
    names = FINGER_NAMES[1:] if len(rest) <= 4 else [*FINGER_NAMES[1:], *(f"finger_{k}" for k in range(5, n))]
    for i, name in zip(rest, names):
        fingers[i].name = name
    notes.append("fingers: " + ", ".join(f"{fingers[i].name} = {fingers[i].distal!r}" for i in rest) +
                 " (ordered from the thumb's side" + (", fewer than four: the names are a guess)" if len(rest) < 4
                                                      else ")"))
    return np.column_stack([x, y, z]), [fingers[thumb], *(fingers[i] for i in rest)]


def _check_flexion(model: mujoco.MjModel, fingers: list[Finger], R: np.ndarray, side: str, notes: list[str]) -> None:
    """A finger flexes towards the palm (+x): move each joint of a non-thumb finger halfway to its larger limit."""
    finger = next((f for f in fingers if f.name != "thumb"), None)
    if finger is None:
        return
    data = mujoco.MjData(model)
    _rest(model, data)
    T0 = _body_pose(model, data, finger.distal)
    local = T0[:3, :3].T @ (finger.tip_point - T0[:3, 3])
    for link in finger.links:
        b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, link)
        for j in range(model.njnt):
            if model.jnt_bodyid[j] == b and model.jnt_limited[j]:
                lo, hi = model.jnt_range[j]
                data.qpos[model.jnt_qposadr[j]] = 0.5 * (hi if abs(hi) >= abs(lo) else lo)
    mujoco.mj_kinematics(model, data)
    T1 = _body_pose(model, data, finger.distal)
    moved = (T1[:3, :3] @ local + T1[:3, 3] - finger.tip_point) @ R[:, 0]
    if moved < 0:
        notes.append(f"palm normal: the {finger.name} finger flexes {-moved * 1e3:.0f} mm away from it: is this a "
                     f"{'left' if side == 'right' else 'right'} hand? (pass --side; unsure)")
    else:
        notes.append(f"palm normal: out of the palm, the side the {finger.name} finger flexes to (sure)")


def _mount(fingers: list[Finger], R: np.ndarray, human: np.ndarray, palm_points: np.ndarray | None,
           notes: list[str]) -> tuple[np.ndarray, float, np.ndarray]:
    """The wrist point (world), the human-to-robot scale and the palm's wrist-side edge (world).

    The human wrist maps to the palm's wrist-side edge (the palm geometry's lowest point along z, under the
    knuckles); the scale is the robot's wrist-to-fingertip distance over the human's (median over the fingers
    other than the thumb): scaled about the wrist, the human's fingertips at rest land on the robot's. A hand
    smaller than the human's keeps scale 1 and the wrist moves back from the edge until the fingertips match."""
    x, y, z = R.T
    non_thumb = [f for f in fingers if f.name in HUMAN_TIP and f.name != "thumb"] or fingers
    knuckles = np.mean([f.base_point for f in non_thumb], axis=0)
    if palm_points is not None and len(palm_points):
        edge = float((palm_points @ z).min())
        source = "the palm geometry's wrist-side edge"
    else:
        edge = float(knuckles @ z) - 0.05
        source = "5 cm below the knuckles (the palm has no geometry: unsure)"
    human_knuckles = np.mean([human[HUMAN_MCP.get(f.name, 9)] for f in non_thumb], axis=0)
    ratios0 = [np.linalg.norm(f.tip_point - knuckles) / np.linalg.norm(human[HUMAN_TIP.get(f.name, 12)]
               - human_knuckles) for f in non_thumb]
    # across the palm (x, y) the human wrist sits where it does relative to the same fingers' knuckles
    across = knuckles - float(np.median(ratios0)) * (x * human_knuckles[0] + y * human_knuckles[1])
    wrist = across + z * (edge - across @ z)
    human_tips = np.array([np.linalg.norm(human[HUMAN_TIP.get(f.name, 12)] - human[0]) for f in non_thumb])
    ratios = [np.linalg.norm(f.tip_point - wrist) / h for f, h in zip(non_thumb, human_tips)]
    ratio = float(np.clip(np.median(ratios), 0.5, 3.0))
    spread = float(np.std(ratios) / np.mean(ratios))
    sure = f"{'sure' if spread < 0.15 else 'unsure'}: they spread {spread * 100:.0f} %"
    if ratio >= 1.0:
        scale = ratio
        notes.append(f"scale: {scale:.3f} (robot / human wrist-to-fingertip distance, median over {len(ratios)} "
                     f"fingers; {sure})")
        notes.append(f"mount: the human wrist on {source}, under the knuckles; palm frames aligned")
        return wrist, scale, wrist
    # A hand smaller than the human's: a scale below 1 would pull every target, the grasp's too, towards the wrist,
    # and the fingertips would close short of what the human holds by (1 - scale) of its distance. Scale 1, and
    # the wrist further from the knuckles, until the human's fingertips at rest land on the robot's.
    tips = np.array([f.tip_point for f in non_thumb])
    back = _wrist_back(tips, wrist, z, human_tips)
    edge, wrist = wrist, wrist - z * back
    notes.append(f"scale: 1 (the robot's wrist-to-fingertip distance is {ratio:.3f} of the human's, median over "
                 f"{len(ratios)} fingers; {sure}: a smaller hand is not scaled down, so that its fingertips reach "
                 "where the human's are)")
    notes.append(f"mount: the human wrist {back * 1e3:.0f} mm further from the knuckles than {source}, so that the "
                 "human's fingertips at rest land on the robot's; palm frames aligned")
    return wrist, 1.0, edge


def _wrist_back(tips: np.ndarray, wrist: np.ndarray, z: np.ndarray, human_tips: np.ndarray) -> float:
    """[m] how far to move ``wrist`` along -``z`` for the median fingertip distance from it to equal the human's
    (``tips`` (n, 3) world, ``human_tips`` (n,) the human's wrist-to-fingertip distances)."""
    lo, hi = 0.0, float(human_tips.max())
    for _ in range(50):  # the distance grows monotonically as the wrist moves back: bisection
        mid = 0.5 * (lo + hi)
        ratio = np.median(np.linalg.norm(tips - (wrist - z * mid), axis=1) / human_tips)
        lo, hi = (mid, hi) if ratio < 1.0 else (lo, mid)
    return 0.5 * (lo + hi)
