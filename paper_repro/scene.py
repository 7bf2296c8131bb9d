"""The synthetic world: an office room with furniture built around a camera trajectory, and its textures.

Pure and seeded: :func:`build_scene` takes the camera path, the texture photos and an
``np.random.Generator`` and returns a :class:`Scene`; it reads no files. The world frame is the ground
truth's (TUM's motion-capture frame, z up). Everything is made of axis-aligned boxes, so every surface is a
textured rectangle (a *face*), which is what makes the renderer in :mod:`paper_repro.render` exact and fast:

- the room is one box seen from inside (floor, ceiling, four walls), around the trajectory's bounding box;
- furniture (desks with legs, open shelves, boxes on the floor or on desks) stands on the floor where some
  camera of the path looks, at least ``clearance_m`` from every camera position and never overlapping;
- every face carries a mip pyramid of an RGB texture tied to the face (texel ``(row, col)`` covers plane
  coordinates ``v, s`` in metres along the face's ``v`` and ``u`` axes), made from real TUM colour frames
  or procedural patterns, with the light of two ceiling lamps baked in.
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
MAX_TEXTURE_PX = 2048  # the longest side of a face texture; larger faces get coarser texels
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


@dataclasses.dataclass(frozen=True)
class Scene:
    """Faces are rectangles ``origin + s * u + t * v`` for ``s`` in ``[0, size[0]]``, ``t`` in ``[0, size[1]]``.

    face_origins_m, face_u, face_v, face_normals: (F, 3); u, v, normal are orthonormal and right-handed
    (``normal = u x v``), the normal pointing to the side the face is seen from. face_sizes_m: (F, 2).
    face_is_room: (F,) bool, the six inward-facing room faces come first. face_texel_m: (F,) metres per
    texel of level 0. textures: per face a tuple of (rows, cols, 3) uint8 RGB mip levels, each half the
    previous (OpenCV's pyrDown: texel ``j`` of level ``l`` is centred on level-0 texel ``j * 2**l``).
    """

    room_min_xyz_m: np.ndarray
    room_max_xyz_m: np.ndarray
    boxes: tuple[Box, ...]
    pieces: tuple[str, ...]
    face_origins_m: np.ndarray
    face_u: np.ndarray
    face_v: np.ndarray
    face_normals: np.ndarray
    face_sizes_m: np.ndarray
    face_is_room: np.ndarray
    face_texel_m: np.ndarray
    textures: tuple[tuple[np.ndarray, ...], ...]

    @property
    def n_faces(self) -> int:
        return len(self.face_origins_m)

    def describe(self) -> dict:
        """A JSON-ready summary: the room box and every piece of furniture's bounding box."""
        pieces = []
        for index, kind in enumerate(self.pieces):
            parts = [b for b in self.boxes if b.piece == index]
            lo = np.min([b.min_xyz_m for b in parts], axis=0)
            hi = np.max([b.max_xyz_m for b in parts], axis=0)
            pieces.append({"kind": kind, "min_xyz_m": _rounded(lo), "max_xyz_m": _rounded(hi)})
        return {
            "room_min_xyz_m": _rounded(self.room_min_xyz_m),
            "room_max_xyz_m": _rounded(self.room_max_xyz_m),
            "furniture": pieces,
            "n_faces": self.n_faces,
        }


def _rounded(v: np.ndarray) -> list[float]:
    return [round(float(x), 4) for x in v]


# --------------------------------------------------------------------------------------------------------
# Faces of boxes


def box_faces(min_xyz: np.ndarray, max_xyz: np.ndarray, inward: bool = False) -> list[tuple[np.ndarray, ...]]:
    """The six faces of an axis-aligned box as (origin, u, v, normal, size) with outward (or inward) normals."""
    eye = np.eye(3)
    faces = []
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


def distance_to_scene(scene: Scene, points_xyz_m: np.ndarray, chunk: int = 8192) -> np.ndarray:
    """(N,) distance in metres from (N, 3) world points to the nearest face rectangle of ``scene``."""
    points = np.asarray(points_xyz_m, dtype=np.float64).reshape(-1, 3)
    out = np.empty(len(points))
    o, u, v, size = scene.face_origins_m, scene.face_u, scene.face_v, scene.face_sizes_m
    for start in range(0, len(points), chunk):
        p = points[start : start + chunk, None, :] - o[None]  # (n, F, 3)
        s = np.clip(np.einsum("nfi,fi->nf", p, u), 0.0, size[:, 0])
        t = np.clip(np.einsum("nfi,fi->nf", p, v), 0.0, size[:, 1])
        closest = s[..., None] * u[None] + t[..., None] * v[None]
        out[start : start + chunk] = np.linalg.norm(p - closest, axis=-1).min(axis=1)
    return out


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


# --------------------------------------------------------------------------------------------------------
# Textures


def _fractal_noise(rng: np.random.Generator, rows: int, cols: int, cell_px: float, octaves: int) -> np.ndarray:
    """Smooth value noise in [0, 1] (rows, cols) float32: octaves of bicubically upsampled random grids."""
    import cv2

    out = np.zeros((rows, cols), np.float32)
    total = 0.0
    for k in range(octaves):
        cell = cell_px / 2**k
        if cell < 2.0:
            break  # finer octaves would only repeat the 2-texel one
        grid = rng.random((int(rows / cell) + 2, int(cols / cell) + 2), dtype=np.float32)
        amplitude = 0.55**k
        up = cv2.resize(grid, (int(grid.shape[1] * cell), int(grid.shape[0] * cell)), interpolation=cv2.INTER_CUBIC)
        out += amplitude * up[:rows, :cols]
        total += amplitude
    if total == 0.0:  # a texture finer than 2 texels per cell has no octave: a flat grey, never 0/0 = NaN
        return np.full((rows, cols), 0.5, np.float32)
    out /= total
    lo, hi = np.percentile(out[:: max(1, rows // 64), :: max(1, cols // 64)], [1, 99])
    return np.clip((out - lo) / max(hi - lo, 1e-6), 0.0, 1.0)


def _palette(rng: np.random.Generator, n: int) -> np.ndarray:
    """(n, 3) float32 RGB colours in [0, 255] of moderate saturation (indoor materials)."""
    import cv2

    hsv = np.stack([rng.uniform(0, 180, n), rng.uniform(20, 140, n), rng.uniform(90, 235, n)], axis=1).astype(np.uint8)
    return cv2.cvtColor(hsv[None], cv2.COLOR_HSV2RGB)[0].astype(np.float32)


def _procedural(rng: np.random.Generator, rows: int, cols: int, texel_m: float) -> np.ndarray:
    """One of a few indoor materials as (rows, cols, 3) float32 RGB: plaster, wood, tiles, carpet, patchwork."""
    kind = int(rng.integers(5))
    colours = _palette(rng, 3)
    if kind == 0:  # plaster / painted wall: soft blotches with fine grain
        n = _fractal_noise(rng, rows, cols, 0.25 / texel_m, 6)
        return colours[0] * (0.75 + 0.5 * n[..., None])
    if kind == 1:  # wood: warped stripes along u
        warp = _fractal_noise(rng, rows, cols, 0.3 / texel_m, 4)
        period = rng.uniform(0.01, 0.04) / texel_m
        rows_idx = np.arange(rows, dtype=np.float32)[:, None]
        grain = 0.5 + 0.5 * np.sin(2 * np.pi * (rows_idx + 12.0 * period * warp) / period)
        fine = _fractal_noise(rng, rows, cols, 0.01 / texel_m, 2)
        t = (0.7 * grain + 0.3 * fine)[..., None]
        return colours[0] * (1 - t) + colours[1] * t
    if kind == 2:  # tiles with mortar lines and per-tile shade
        tile = rng.uniform(0.1, 0.4) / texel_m
        r = np.arange(rows, dtype=np.float32)[:, None] / tile
        c = np.arange(cols, dtype=np.float32)[None, :] / tile
        shade = rng.uniform(0.8, 1.2, (int(rows / tile) + 2, int(cols / tile) + 2)).astype(np.float32)
        t = shade[r.astype(int), c.astype(int)][..., None]
        mortar = ((r % 1.0) < 0.04) | ((c % 1.0) < 0.04)
        fine = _fractal_noise(rng, rows, cols, 0.02 / texel_m, 3)[..., None]
        out = colours[0] * t * (0.85 + 0.3 * fine)
        out[mortar] = colours[1] * 0.6
        return out
    if kind == 3:  # carpet / fabric: strong fine grain on a slow variation
        coarse = _fractal_noise(rng, rows, cols, 0.5 / texel_m, 3)[..., None]
        fine = _fractal_noise(rng, rows, cols, 0.006 / texel_m, 2)[..., None]
        return colours[0] * (0.6 + 0.4 * coarse) * (0.7 + 0.6 * fine)
    # patchwork of overlapping rectangles (posters, papers, book spines)
    out = np.empty((rows, cols, 3), np.float32)
    out[:] = colours[2]
    for _ in range(int(rng.integers(20, 60))):
        h, w = rng.uniform(0.05, 0.5, 2) / texel_m
        r0, c0 = rng.uniform(-0.2, 1.0) * rows, rng.uniform(-0.2, 1.0) * cols
        rs, cs = slice(max(int(r0), 0), max(int(r0 + h), 0)), slice(max(int(c0), 0), max(int(c0 + w), 0))
        out[rs, cs] = _palette(rng, 1)[0]
    fine = _fractal_noise(rng, rows, cols, 0.03 / texel_m, 3)[..., None]
    return out * (0.85 + 0.3 * fine)


def _photo_texture(
    rng: np.random.Generator, photos: Sequence[np.ndarray], rows: int, cols: int, texel_m: float, tile_m: float
) -> np.ndarray:
    """(rows, cols, 3) float32: a random crop of a TUM frame, colour-jittered, mirror-tiled at ``tile_m`` wide."""
    import cv2

    photo = photos[int(rng.integers(len(photos)))]
    h, w = photo.shape[:2]
    scale = rng.uniform(0.5, 1.0)
    ch, cw = int(h * scale), int(w * scale)
    r0, c0 = int(rng.integers(0, h - ch + 1)), int(rng.integers(0, w - cw + 1))
    crop = photo[r0 : r0 + ch, c0 : c0 + cw]
    tile_cols = max(int(round(tile_m / texel_m)), 8)
    tile_rows = max(int(round(tile_cols * ch / cw)), 8)
    tile = cv2.resize(crop, (tile_cols, tile_rows), interpolation=cv2.INTER_AREA)
    gain = rng.uniform(0.8, 1.2, 3).astype(np.float32)
    if rng.random() < 0.5:
        tile = tile[:, ::-1]
    block = np.concatenate([tile, tile[:, ::-1]], axis=1)
    block = np.concatenate([block, block[::-1]], axis=0)  # a mirrored 2x2 block tiles without seams
    r_off, c_off = int(rng.integers(block.shape[0])), int(rng.integers(block.shape[1]))
    rows_idx = (np.arange(rows) + r_off) % block.shape[0]
    cols_idx = (np.arange(cols) + c_off) % block.shape[1]
    return block.take(rows_idx, axis=0).take(cols_idx, axis=1).astype(np.float32) * gain


def _orient_photo(image_fn, rows: int, cols: int, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Lay a photo texture on a face so that on walls the picture's top points up (+z)."""
    if abs(v[2]) > 0.5:  # v vertical: texture rows run along z
        img = image_fn(rows, cols)
        return img[::-1] if v[2] > 0 else img
    if abs(u[2]) > 0.5:  # u vertical: build the picture with z along its rows, then transpose
        img = image_fn(cols, rows)
        return np.ascontiguousarray((img[::-1] if u[2] > 0 else img).transpose(1, 0, 2))
    return image_fn(rows, cols)


def _lighting(
    origin: np.ndarray,
    u: np.ndarray,
    v: np.ndarray,
    normal: np.ndarray,
    size: np.ndarray,
    lights: np.ndarray,
    rows: int,
    cols: int,
    ambient: float,
) -> np.ndarray:
    """(rows, cols) float32 gain: ambient plus Lambertian light from point lamps (cos / distance^2)."""
    import cv2

    step = 16
    gr, gc = max(rows // step, 2), max(cols // step, 2)
    s = (np.arange(gc) + 0.5) / gc * size[0]
    t = (np.arange(gr) + 0.5) / gr * size[1]
    points = origin + s[None, :, None] * u + t[:, None, None] * v  # (gr, gc, 3)
    light = np.zeros((gr, gc))
    for lamp in lights:
        to_lamp = lamp - points
        dist = np.linalg.norm(to_lamp, axis=-1)
        light += np.maximum(to_lamp @ normal, 0.0) / dist**3
    # A floor 1.5 m under one lamp is the reference brightness.
    gain = ambient + (1.0 - ambient) * np.minimum(light * 1.5**2, 1.4)
    return cv2.resize(gain.astype(np.float32), (cols, rows), interpolation=cv2.INTER_LINEAR)


def _mip_pyramid(texture: np.ndarray) -> tuple[np.ndarray, ...]:
    import cv2

    levels = [texture]
    while min(levels[-1].shape[:2]) >= 16 and len(levels) < 8:
        levels.append(cv2.pyrDown(levels[-1]))
    return tuple(levels)


# --------------------------------------------------------------------------------------------------------


def build_scene(
    positions_xyz_m: np.ndarray,
    rotations: np.ndarray,
    camera: Camera,
    photos: Sequence[np.ndarray],
    config: SynthSceneConfig,
    rng: np.random.Generator,
) -> Scene:
    """Build a room with furniture around a camera path, all drawn from ``rng``.

    positions_xyz_m: (N, 3) camera positions in the world frame (z up), metres; rotations: (N, 3, 3)
    camera-to-world rotations of the same poses (used to put furniture where the cameras look).
    photos: (H, W, 3) uint8 RGB images used as textures (may be empty if ``config.photo_fraction`` is 0).
    """
    positions = np.asarray(positions_xyz_m, dtype=np.float64).reshape(-1, 3)
    rotations = np.asarray(rotations, dtype=np.float64).reshape(-1, 3, 3)
    if len(positions) == 0 or len(rotations) != len(positions):
        raise ValueError(f"build_scene needs N >= 1 positions and N rotations. Received: {positions.shape}")
    if config.photo_fraction > 0 and not photos:
        raise ValueError("build_scene needs texture photos when photo_fraction > 0")
    room_lo, room_hi, pieces, boxes = _layout(positions, rotations, camera, config, rng)
    faces = _visible_faces(boxes, room_lo, room_hi)

    centre = (room_lo + room_hi) / 2
    half = (room_hi - room_lo) / 2
    lights = np.array(
        [
            [
                centre[0] + rng.uniform(-0.5, 0.5) * half[0],
                centre[1] + rng.uniform(-0.5, 0.5) * half[1],
                room_hi[2] - 0.1,
            ]
            for _ in range(2)
        ]
    )
    textures, texels = [], []
    for origin, u, v, normal, size, _is_room in faces:
        texel = max(config.texel_m, float(size.max()) / MAX_TEXTURE_PX)
        cols, rows = (max(int(np.ceil(x / texel)), 2) for x in size)
        if photos and rng.random() < config.photo_fraction:
            tile_m = _draw(rng, config.photo_tile_m)
            image = _orient_photo(
                lambda r, c, tile_m=tile_m, texel=texel: _photo_texture(rng, photos, r, c, texel, tile_m),
                rows,
                cols,
                u,
                v,
            )
        else:
            image = _procedural(rng, rows, cols, texel)
        image = image * _lighting(origin, u, v, normal, size, lights, rows, cols, config.ambient)[..., None]
        textures.append(_mip_pyramid(np.clip(image, 0, 255).astype(np.uint8)))
        texels.append(texel)

    def stack(k: int) -> np.ndarray:
        return np.array([f[k] for f in faces], dtype=np.float64)

    return Scene(
        room_min_xyz_m=room_lo,
        room_max_xyz_m=room_hi,
        boxes=tuple(boxes),
        pieces=tuple(pieces),
        face_origins_m=stack(0),
        face_u=stack(1),
        face_v=stack(2),
        face_normals=stack(3),
        face_sizes_m=stack(4),
        face_is_room=np.array([f[5] for f in faces], dtype=bool),
        face_texel_m=np.array(texels),
        textures=tuple(textures),
    )
