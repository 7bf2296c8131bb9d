"""Rendering a :class:`~paper_repro.synth.scene.Scene` through a pinhole camera (ideal images).

Pure functions of arrays. The ideal renders are exact: every surface is a planar rectangle, so along the
ray of pixel ``q = (x, y, 1)`` (pixel centres at integer coordinates, as in TUM's intrinsics) the inverse
depth ``1 / z`` and the plane coordinates times ``1 / z`` are *affine* in ``q``. Per face that is one 3x3
matrix ``M`` with ``M q = (s / z, t / z, 1 / z)``:

- depth: a z-buffer on inverse depth, each face evaluated only inside the bounding box of its projected,
  near-plane-clipped rectangle, and exactly inside it (``0 <= s <= size_u``, ``0 <= t <= size_v``); the
  room, seen from inside, is simply the largest inverse depth of its six planes;
- colour: per visible face one ``cv2.warpPerspective`` of its texture through ``M`` (a homography), at the
  mip level matching the face's pixel footprint (neighbouring levels blended across the middle of each
  octave, so that levels change smoothly as the camera moves), copied where that face is nearest.

The Kinect-like sensor model that turns these ideal images into measured-looking ones is
:mod:`paper_repro.synth.sensor`. There is no lens distortion (real fr1/fr2 images have some; see
:data:`paper_repro.tum.sequences.CAMERAS`).
"""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np

from paper_repro.synth.scene import Scene
from paper_repro.tum.sequences import Camera

NEAR_PLANE_M = 0.01  # faces are clipped here before their image bounding box is taken
MIP_SAMPLE_STRIDE = 4  # pixels sampled per axis to estimate each face's footprint
MIP_BLEND = (1 / 3, 2 / 3)  # a fractional level blends two levels only in this part of the octave
TILE_ROWS = 32  # large faces are warped in bands of rows, each cut to the face's columns
TILE_MIN_PX = 32 * 640  # ... when their box covers more pixels than this


@dataclasses.dataclass(frozen=True)
class FaceProjection:
    """Per-face quantities for one camera pose (F faces).

    front: (F,) the camera is on the face's visible side. bbox: (F, 4) int ``x0, x1, y0, y1`` (half-open,
    clipped to the image; empty when ``x0 >= x1``). plane: (F, 3, 3) float64 ``M`` with
    ``M @ (x, y, 1) = (s, t, 1) / z``. inside: (F, 2, 3) float32 rows ``r`` with ``|r . q| <= 1 / z`` exactly
    on the rectangle.
    """

    front: np.ndarray
    bbox: np.ndarray
    plane: np.ndarray
    inside: np.ndarray


def project_faces(scene: Scene, camera: Camera, pose_wc: np.ndarray) -> FaceProjection:
    """Project every face of ``scene`` for one camera-to-world pose (4, 4)."""
    pose = np.asarray(pose_wc, dtype=np.float64)
    rot, t = pose[:3, :3], pose[:3, 3]
    ray = rot @ np.linalg.inv(camera.matrix)  # pixel -> world ray with unit camera z
    o, u, v, n, size = scene.face_origins_m, scene.face_u, scene.face_v, scene.face_normals, scene.face_sizes_m
    h = np.einsum("fi,fi->f", n, o - t)  # < 0 when the camera is on the normal's side
    front = h < -1e-9
    safe_h = np.where(front | (h > 1e-9), h, -1e-9)
    inv_depth = (n @ ray) / safe_h[:, None]
    s_row = np.einsum("fi,fi->f", u, t - o)[:, None] * inv_depth + u @ ray
    t_row = np.einsum("fi,fi->f", v, t - o)[:, None] * inv_depth + v @ ray
    plane = np.stack([s_row, t_row, inv_depth], axis=1)
    inside = np.stack([2.0 * s_row / size[:, :1] - inv_depth, 2.0 * t_row / size[:, 1:] - inv_depth], axis=1).astype(
        np.float32
    )

    # Bounding boxes of the rectangles clipped to z >= NEAR_PLANE_M: corners in front plus edge crossings.
    offsets = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], dtype=np.float64)
    corners = (
        o[:, None]
        + (offsets[None, :, :1] * size[:, None, :1]) * u[:, None]
        + (offsets[None, :, 1:] * size[:, None, 1:]) * v[:, None]
    )
    cam = (corners - t) @ rot  # (F, 4, 3) camera coordinates
    nxt = np.roll(cam, -1, axis=1)
    za, zb = cam[..., 2], nxt[..., 2]
    crosses = (za - NEAR_PLANE_M) * (zb - NEAR_PLANE_M) < 0
    with np.errstate(divide="ignore", invalid="ignore"):
        frac = np.where(crosses, (NEAR_PLANE_M - za) / (zb - za), 0.0)
    cut = cam + frac[..., None] * (nxt - cam)
    points = np.concatenate([cam, cut], axis=1)
    valid = np.concatenate([za >= NEAR_PLANE_M, crosses], axis=1)
    z = np.where(valid, points[..., 2], 1.0)
    px = np.where(valid, camera.fx * points[..., 0] / z + camera.cx, np.nan)
    py = np.where(valid, camera.fy * points[..., 1] / z + camera.cy, np.nan)
    any_valid = valid.any(axis=1)
    with np.errstate(invalid="ignore"):
        lo_x = np.where(any_valid, np.nanmin(np.where(valid, px, np.inf), axis=1), 0)
        hi_x = np.where(any_valid, np.nanmax(np.where(valid, px, -np.inf), axis=1), -1)
        lo_y = np.where(any_valid, np.nanmin(np.where(valid, py, np.inf), axis=1), 0)
        hi_y = np.where(any_valid, np.nanmax(np.where(valid, py, -np.inf), axis=1), -1)
    bbox = np.stack(
        [
            np.clip(np.floor(lo_x) - 1, 0, camera.width),
            np.clip(np.ceil(hi_x) + 2, 0, camera.width),
            np.clip(np.floor(lo_y) - 1, 0, camera.height),
            np.clip(np.ceil(hi_y) + 2, 0, camera.height),
        ],
        axis=1,
    ).astype(np.int64)
    bbox[~(front & any_valid)] = 0
    return FaceProjection(front=front, bbox=bbox, plane=plane, inside=inside)


def _affine(row: np.ndarray, xs: np.ndarray, ys: np.ndarray, out: np.ndarray) -> np.ndarray:
    """``row . (x, y, 1)`` on the grid ``ys`` x ``xs`` into ``out`` (float32; one broadcast add)."""
    r = row.astype(np.float32)
    return np.add((r[0] * xs + r[2])[None, :], (r[1] * ys)[:, None], out=out)


def render_inverse_depth(
    scene: Scene,
    camera: Camera,
    pose_wc: np.ndarray,
    projection: FaceProjection | None = None,
    with_ids: bool = True,
) -> tuple[np.ndarray, np.ndarray | None]:
    """Ideal inverse depth (H, W) float32 in 1/m (> 0 everywhere) and face index (H, W) int16 of each pixel
    (``None`` without ``with_ids``). The camera must be inside the room box."""
    proj = projection if projection is not None else project_faces(scene, camera, pose_wc)
    height, width = camera.height, camera.width
    xs = np.arange(width, dtype=np.float32)
    ys = np.arange(height, dtype=np.float32)
    corners = np.array([[0, 0, 1], [width, 0, 1], [0, height, 1], [width, height, 1]])
    inv_depth = np.zeros((height, width), np.float32)
    ids = np.zeros((height, width), np.int16) if with_ids else None
    # Scratch buffers, reused by every face (views of the first h * w elements).
    scratch_w, scratch_a, scratch_b = (np.empty(height * width, np.float32) for _ in range(3))
    scratch_hit, scratch_near = (np.empty(height * width, bool) for _ in range(2))

    def view(buffer: np.ndarray, h: int, w: int) -> np.ndarray:
        return buffer[: h * w].reshape(h, w)

    for f in np.flatnonzero(scene.face_is_room):
        row = proj.plane[f, 2]
        if not proj.front[f] or (corners @ row).max() <= 0:
            continue  # the camera looks away from this wall everywhere
        w = _affine(row, xs, ys, view(scratch_w, height, width))
        if ids is None:
            np.maximum(inv_depth, w, out=inv_depth)
            continue
        nearer = np.greater(w, inv_depth, out=view(scratch_hit, height, width))
        np.copyto(inv_depth, w, where=nearer)
        np.copyto(ids, f, where=nearer)

    furniture = np.flatnonzero(
        ~scene.face_is_room & (proj.bbox[:, 0] < proj.bbox[:, 1]) & (proj.bbox[:, 2] < proj.bbox[:, 3])
    )
    # Nearest first, so that faces hidden behind nearer ones are skipped by the test below.
    nearest_w = np.abs(proj.plane[furniture, 2]) @ np.array([width, height, 1.0])
    for f in furniture[np.argsort(-nearest_w)]:
        x0, x1, y0, y1 = proj.bbox[f]
        region = inv_depth[y0:y1, x0:x1]
        row = proj.plane[f, 2]
        box_corners = np.array([[x0, y0, 1], [x1 - 1, y0, 1], [x0, y1 - 1, 1], [x1 - 1, y1 - 1, 1]], dtype=np.float64)
        if (box_corners @ row).max() < region.min():
            continue  # everything in its box is nearer already (inverse depth is affine: extremes at corners)
        bx, by = xs[x0:x1], ys[y0:y1]
        h, w_ = y1 - y0, x1 - x0
        w = _affine(row, bx, by, view(scratch_w, h, w_))
        a = np.abs(_affine(proj.inside[f, 0], bx, by, view(scratch_a, h, w_)), out=view(scratch_a, h, w_))
        b = np.abs(_affine(proj.inside[f, 1], bx, by, view(scratch_b, h, w_)), out=view(scratch_b, h, w_))
        np.maximum(a, b, out=a)
        hit = np.less_equal(a, w, out=view(scratch_hit, h, w_))
        hit &= np.greater(w, region, out=view(scratch_near, h, w_))
        np.copyto(region, w, where=hit)
        if ids is not None:
            np.copyto(ids[y0:y1, x0:x1], f, where=hit)
    return inv_depth, ids


def render_depth(scene: Scene, camera: Camera, pose_wc: np.ndarray) -> np.ndarray:
    """Ideal (noise-free, unlimited range) depth (H, W) float32 in metres along the camera's z axis."""
    inv_depth, _ = render_inverse_depth(scene, camera, pose_wc, with_ids=False)
    return 1.0 / inv_depth


def visible_face_boxes(ids: np.ndarray, n_faces: int) -> dict[int, tuple[int, int, int, int]]:
    """Face index -> tight image bounding box ``(x0, x1, y0, y1)`` (half-open) of the pixels it covers."""
    height, width = ids.shape
    keys = ids.astype(np.int64)
    row_counts = np.bincount((keys + n_faces * np.arange(height)[:, None]).ravel(), minlength=height * n_faces)
    col_counts = np.bincount((keys + n_faces * np.arange(width)[None, :]).ravel(), minlength=width * n_faces)
    rows = row_counts.reshape(height, n_faces) > 0
    cols = col_counts.reshape(width, n_faces) > 0
    boxes = {}
    for f in np.flatnonzero(rows.any(axis=0)):
        r, c = np.flatnonzero(rows[:, f]), np.flatnonzero(cols[:, f])
        boxes[int(f)] = (int(c[0]), int(c[-1]) + 1, int(r[0]), int(r[-1]) + 1)
    return boxes


def _texture_levels(
    scene: Scene,
    camera: Camera,
    pose_wc: np.ndarray,
    inv_depth: np.ndarray,
    ids: np.ndarray,
    boxes: dict[int, tuple[int, int, int, int]],
    mip_bias: float,
) -> dict[int, float]:
    """Visible face -> fractional mip level from its mean pixel footprint (metres per pixel vs texel size)."""
    k = MIP_SAMPLE_STRIDE
    sub_ids = ids[k // 2 :: k, k // 2 :: k].ravel()
    sub_w = inv_depth[k // 2 :: k, k // 2 :: k].ravel().astype(np.float64)
    ys, xs = np.mgrid[k // 2 : camera.height : k, k // 2 : camera.width : k]
    n_faces = scene.n_faces
    counts = np.bincount(sub_ids, minlength=n_faces).astype(np.float64)
    sums_w = np.bincount(sub_ids, weights=sub_w, minlength=n_faces)
    sums_x = np.bincount(sub_ids, weights=xs.ravel().astype(np.float64), minlength=n_faces)
    sums_y = np.bincount(sub_ids, weights=ys.ravel().astype(np.float64), minlength=n_faces)
    rot = np.asarray(pose_wc, dtype=np.float64)[:3, :3]
    focal = 0.5 * (camera.fx + camera.fy)
    levels = {}
    for f, (x0, _x1, y0, _y1) in boxes.items():
        if counts[f] > 0:
            w = sums_w[f] / counts[f]
            x, y = sums_x[f] / counts[f], sums_y[f] / counts[f]
        else:  # a sliver between samples: its footprint hardly matters
            hit = np.argwhere(ids[y0:_y1, x0:_x1] == f)[0]
            y, x = y0 + hit[0], x0 + hit[1]
            w = float(inv_depth[y, x])
        ray = np.array([(x - camera.cx) / camera.fx, (y - camera.cy) / camera.fy, 1.0])
        distance = np.linalg.norm(ray) / w
        cos = float(abs(float((rot.T @ scene.face_normals[f]) @ ray)) / np.linalg.norm(ray))
        # Geometric mean of the footprint across (distance / f) and along (/ cos) the slant.
        footprint = distance / (focal * np.sqrt(max(cos, 0.05)))
        level = np.log2(footprint / scene.face_texel_m[f]) + mip_bias
        levels[f] = float(np.clip(level, 0.0, len(scene.textures[f]) - 1))
    return levels


def _warp(texture: np.ndarray, homography: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    return cv2.warpPerspective(
        texture, homography, size, flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP, borderMode=cv2.BORDER_REPLICATE
    )


def _mip_weights(level: float) -> list[tuple[int, float]]:
    """Levels and weights for a fractional level: one level, blended with the next across the middle third.

    A narrow blend keeps level changes smooth while most faces need a single warp.
    """
    low = int(np.floor(level))
    frac = float(np.clip((level - low - MIP_BLEND[0]) / (MIP_BLEND[1] - MIP_BLEND[0]), 0.0, 1.0))
    if frac == 0.0:
        return [(low, 1.0)]
    if frac == 1.0:
        return [(low + 1, 1.0)]
    return [(low, 1.0 - frac), (low + 1, frac)]


def _tiles(mask: np.ndarray, x0: int, y0: int) -> list[tuple[int, int, int, int]]:
    """Split a face's box into bands of rows, each cut to the columns the face covers in it."""
    height, width = mask.shape
    if height * width <= TILE_MIN_PX:
        return [(x0, x0 + width, y0, y0 + height)]
    tiles = []
    for top in range(0, height, TILE_ROWS):
        cols = np.flatnonzero(mask[top : top + TILE_ROWS].any(axis=0))
        if cols.size:
            tiles.append((x0 + int(cols[0]), x0 + int(cols[-1]) + 1, y0 + top, y0 + min(top + TILE_ROWS, height)))
    return tiles


def render_rgb(scene: Scene, camera: Camera, pose_wc: np.ndarray, mip_bias: float = 0.0) -> np.ndarray:
    """Ideal colour image (H, W, 3) uint8 RGB for one pose."""
    proj = project_faces(scene, camera, pose_wc)
    inv_depth, ids = render_inverse_depth(scene, camera, pose_wc, proj)
    if ids is None:  # with_ids defaults to True
        raise RuntimeError("render_inverse_depth returned no face indices")
    boxes = visible_face_boxes(ids, scene.n_faces)
    levels = _texture_levels(scene, camera, pose_wc, inv_depth, ids, boxes, mip_bias)
    image = np.zeros((camera.height, camera.width, 3), np.uint8)
    for f, (x0, x1, y0, y1) in boxes.items():
        mask = (ids[y0:y1, x0:x1] == f).view(np.uint8)
        texel = scene.face_texel_m[f]
        picks = _mip_weights(levels[f])
        for tx0, tx1, ty0, ty1 in _tiles(mask, x0, y0):
            shift = np.array([[1.0, 0.0, tx0], [0.0, 1.0, ty0], [0.0, 0.0, 1.0]])
            to_plane = proj.plane[f] @ shift
            warped: np.ndarray | None = None
            for lvl, weight in picks:
                scale = 2.0**lvl
                # Level-l texel j is centred on plane coordinate (j * 2^l + 0.5) * texel (pyrDown's alignment).
                to_texel = np.array(
                    [[1 / (texel * scale), 0, -0.5 / scale], [0, 1 / (texel * scale), -0.5 / scale], [0, 0, 1]]
                )
                part = _warp(scene.textures[f][lvl], to_texel @ to_plane, (tx1 - tx0, ty1 - ty0))
                warped = part if warped is None else cv2.addWeighted(warped, picks[0][1], part, weight, 0.0)
            if warped is None:  # _mip_weights always gives at least one level
                raise RuntimeError(f"no mip level picked for face {f} at level {levels[f]}")
            cv2.copyTo(warped, mask[ty0 - y0 : ty1 - y0, tx0 - x0 : tx1 - x0], image[ty0:ty1, tx0:tx1])
    return image
