"""The room and its furniture: axis-aligned boxes laid out around a camera path, and their visible faces.

Pure and seeded (the caller's ``np.random.Generator``); the world frame is the ground truth's (z up). See
:mod:`paper_repro.synth.scene` for how the faces become a textured :class:`~paper_repro.synth.scene.Scene`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from paper_repro.config import SynthSceneConfig
from paper_repro.tum.sequences import Camera

# Geometry tolerances, not tuning: gaps keep distinct surfaces from being coplanar (no z-fighting).
WALL_GAP_M = 0.02  # furniture keeps off the walls by this much
PIECE_GAP_M = 0.02  # ... and off other furniture
CONTACT_EPS_M = 1e-3  # a face this close to the inside of another box is hidden for good
PLACEMENT_ATTEMPTS = 80  # random tries per piece of furniture before it is left out

# Typical office furniture, in metres: (min, max) of a uniform draw. A catalogue, not tuned values.
DESK_SIZE_M = {"width": (1.0, 1.6), "depth": (0.6, 0.8), "height": (0.70, 0.76)}
DESK_TOP_M, DESK_LEG_M = 0.03, 0.05
SHELF_SIZE_M = {"width": (0.6, 1.2), "depth": (0.3, 0.45), "height": (0.9, 2.0)}
SHELF_PANEL_M, SHELF_PITCH_M = 0.02, 0.35
BOX_SIZE_M = {"width": (0.2, 0.6), "depth": (0.2, 0.6), "height": (0.15, 0.5)}


@dataclasses.dataclass(frozen=True)
class Box:
    """A solid axis-aligned box, part of one piece of furniture (``piece`` indexes :attr:`Scene.pieces`)."""

    kind: str
    piece: int
    min_xyz_m: np.ndarray
    max_xyz_m: np.ndarray


# --------------------------------------------------------------------------------------------------------
# Faces of boxes


def box_faces(min_xyz: np.ndarray, max_xyz: np.ndarray, inward: bool = False) -> list[tuple[np.ndarray, ...]]:
    """The six faces of an axis-aligned box as (origin, u, v, normal, size) with outward (or inward) normals."""
    eye = np.eye(3)
    faces: list[tuple[np.ndarray, ...]] = []
    for k in range(3):
        i, j = (k + 1) % 3, (k + 2) % 3
        for side in (0, 1):
            origin = np.array(min_xyz, dtype=np.float64)
            origin[k] = (min_xyz, max_xyz)[side][k]
            outward_positive = side == 1
            # cross(e_i, e_j) = +e_k: (u, v) = (e_i, e_j) gives a +k normal, (e_j, e_i) a -k normal.
            positive = outward_positive != inward
            u, v = (eye[i], eye[j]) if positive else (eye[j], eye[i])
            size = np.array([(max_xyz - min_xyz) @ u, (max_xyz - min_xyz) @ v])
            faces.append((origin, u, v, np.cross(u, v), size))
    return faces


def _inside_box(points: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    return np.all((points > lo) & (points < hi), axis=-1)


def point_box_distance(points: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """(N,) Euclidean distance from (N, 3) points to a solid axis-aligned box (0 inside)."""
    d = np.maximum(np.maximum(lo - points, 0.0), points - hi)
    return np.linalg.norm(d, axis=-1)


# --------------------------------------------------------------------------------------------------------
# Layout


def _draw(rng: np.random.Generator, span: Sequence[float]) -> float:
    return float(rng.uniform(span[0], span[1]))


def _room_exit_distance(origin: np.ndarray, direction: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> float:
    with np.errstate(divide="ignore"):
        far = np.where(direction > 0, (hi - origin) / direction, (lo - origin) / direction)
    return float(np.min(far[np.isfinite(far)]))


def _desk_parts(lo: np.ndarray, hi: np.ndarray) -> list[tuple[str, np.ndarray, np.ndarray]]:
    top_lo = np.array([lo[0], lo[1], hi[2] - DESK_TOP_M])
    parts = [("desk_top", top_lo, hi.copy())]
    inset = 0.03
    for x in (lo[0] + inset, hi[0] - inset - DESK_LEG_M):
        for y in (lo[1] + inset, hi[1] - inset - DESK_LEG_M):
            parts.append(
                ("desk_leg", np.array([x, y, lo[2]]), np.array([x + DESK_LEG_M, y + DESK_LEG_M, hi[2] - DESK_TOP_M]))
            )
    return parts


def _shelf_parts(lo: np.ndarray, hi: np.ndarray, front_axis: int, front_positive: bool) -> list:
    """An open shelf: two sides, a back, a bottom, a top and boards, opening towards ``front_axis``."""
    side_axis = 1 - front_axis
    t = SHELF_PANEL_M
    parts = []
    for at_max in (False, True):
        a, b = lo.copy(), hi.copy()
        if at_max:
            a[side_axis] = hi[side_axis] - t
        else:
            b[side_axis] = lo[side_axis] + t
        parts.append(("shelf_side", a, b))
    a, b = lo.copy(), hi.copy()
    if front_positive:
        b[front_axis] = lo[front_axis] + t
    else:
        a[front_axis] = hi[front_axis] - t
    a[side_axis] += t
    b[side_axis] -= t
    parts.append(("shelf_back", a, b))
    height = hi[2] - lo[2]
    n_boards = max(2, int(height / SHELF_PITCH_M) + 1)
    for k in range(n_boards):
        z = lo[2] + k * (height - t) / (n_boards - 1)
        a, b = lo.copy(), hi.copy()
        a[side_axis] += t
        b[side_axis] -= t
        if front_positive:
            a[front_axis] += t
        else:
            b[front_axis] -= t
        a[2], b[2] = z, z + t
        parts.append(("shelf_board", a, b))
    return parts


def _layout(
    positions: np.ndarray,
    rotations: np.ndarray,
    camera: Camera,
    config: SynthSceneConfig,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray, list[str], list[Box]]:
    lo_path, hi_path = positions.min(axis=0), positions.max(axis=0)
    margins = rng.uniform(config.room_margin_m[0], config.room_margin_m[1], size=4)
    room_lo = np.array(
        [lo_path[0] - margins[0], lo_path[1] - margins[1], lo_path[2] - _draw(rng, config.floor_below_m)]
    )
    ceiling = max(hi_path[2] + _draw(rng, config.ceiling_above_m), room_lo[2] + config.min_room_height_m)
    room_hi = np.array([hi_path[0] + margins[2], hi_path[1] + margins[3], ceiling])

    k_inv = np.linalg.inv(camera.matrix)
    kinds = ["desk"] * config.n_desks + ["shelf"] * config.n_shelves + ["box"] * config.n_boxes
    pieces: list[str] = []
    boxes: list[Box] = []
    extents: list[tuple[np.ndarray, np.ndarray]] = []  # per piece: its bounding box
    desk_tops: list[tuple[int, np.ndarray, np.ndarray]] = []
    for kind in kinds:
        for _ in range(PLACEMENT_ATTEMPTS):
            i = int(rng.integers(len(positions)))
            pixel = np.array([rng.uniform(0.15, 0.85) * camera.width, rng.uniform(0.15, 0.85) * camera.height, 1.0])
            direction = rotations[i] @ (k_inv @ pixel)
            direction /= np.linalg.norm(direction)
            reach = _room_exit_distance(positions[i], direction, room_lo, room_hi) - 0.3
            d_lo, d_hi = config.furniture_distance_m
            if reach <= d_lo:
                continue
            target = positions[i] + _draw(rng, (d_lo, min(d_hi, reach))) * direction
            sizes = {"desk": DESK_SIZE_M, "shelf": SHELF_SIZE_M, "box": BOX_SIZE_M}[kind]
            w, d, h = (_draw(rng, sizes[key]) for key in ("width", "depth", "height"))
            if rng.random() < 0.5:
                w, d = d, w
            base_z = room_lo[2]
            support = None
            if kind == "box":
                for piece, top_lo, top_hi in desk_tops:
                    inside = np.all(target[:2] > top_lo[:2]) and np.all(target[:2] < top_hi[:2])
                    if inside and target[2] > top_hi[2] - 0.3:
                        support, base_z = piece, top_hi[2]
                        w, d = min(w, 0.8 * (top_hi[0] - top_lo[0])), min(d, 0.8 * (top_hi[1] - top_lo[1]))
                        break
            lo = np.array([target[0] - w / 2, target[1] - d / 2, base_z])
            hi = np.array([target[0] + w / 2, target[1] + d / 2, base_z + h])
            if support is not None:  # top_lo, top_hi: the supporting desk's top, from the loop above
                shift_lo = np.maximum(top_lo[:2] + PIECE_GAP_M - lo[:2], 0.0)
                shift_hi = np.minimum(top_hi[:2] - PIECE_GAP_M - hi[:2], 0.0)
                lo[:2] += shift_lo + shift_hi
                hi[:2] += shift_lo + shift_hi
            if np.any(lo[:2] < room_lo[:2] + WALL_GAP_M) or np.any(hi > room_hi - WALL_GAP_M):
                continue
            if point_box_distance(positions, lo, hi).min() < config.clearance_m:
                continue
            overlaps = any(
                np.all(lo < e_hi + PIECE_GAP_M) and np.all(hi > e_lo - PIECE_GAP_M)
                for p, (e_lo, e_hi) in enumerate(extents)
                if p != support
            )
            if overlaps:
                continue
            if support is not None and (np.any(lo[:2] < top_lo[:2]) or np.any(hi[:2] > top_hi[:2])):
                continue
            piece = len(pieces)
            if kind == "desk":
                parts = _desk_parts(lo, hi)
                desk_tops.append((piece, parts[0][1], parts[0][2]))
            elif kind == "shelf":
                towards = positions[i] - (lo + hi) / 2
                front_axis = int(np.argmax(np.abs(towards[:2])))
                parts = _shelf_parts(lo, hi, front_axis, bool(towards[front_axis] > 0))
            else:
                parts = [("box", lo, hi)]
            pieces.append(kind)
            extents.append((lo, hi))
            boxes.extend(Box(name, piece, a, b) for name, a, b in parts)
            break
    return room_lo, room_hi, pieces, boxes


def _visible_faces(boxes: list[Box], room_lo: np.ndarray, room_hi: np.ndarray) -> list[tuple]:
    """Faces of the room and furniture, without those pressed against another box or the room's outside."""
    faces = [(*f, True) for f in box_faces(room_lo, room_hi, inward=True)]
    for index, box in enumerate(boxes):
        for origin, u, v, normal, size in box_faces(box.min_xyz_m, box.max_xyz_m):
            corners = np.array(
                [origin + a * size[0] * u + b * size[1] * v for a, b in ((0.01, 0.01), (0.99, 0.01), (0.01, 0.99))]
            )
            corners = np.vstack([corners, origin + 0.99 * size[0] * u + 0.99 * size[1] * v])
            probe = corners + CONTACT_EPS_M * normal
            if not np.all(_inside_box(probe, room_lo, room_hi)):
                continue
            hidden = any(
                np.all(_inside_box(probe, other.min_xyz_m, other.max_xyz_m))
                for j, other in enumerate(boxes)
                if j != index
            )
            if not hidden:
                faces.append((origin, u, v, normal, size, False))
    return faces
