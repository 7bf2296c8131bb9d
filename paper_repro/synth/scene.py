"""The synthetic world: an office room with furniture built around a camera trajectory, and its textures.

Pure and seeded: :func:`build_scene` takes the camera path, the texture photos and an
``np.random.Generator`` and returns a :class:`Scene`; it reads no files. The world frame is the ground
truth's (TUM's motion-capture frame, z up). Everything is made of axis-aligned boxes, so every surface is a
textured rectangle (a *face*), which is what makes the renderer in :mod:`paper_repro.synth.render` exact and fast:

- the room is one box seen from inside (floor, ceiling, four walls), around the trajectory's bounding box;
- furniture (desks with legs, open shelves, boxes on the floor or on desks) stands on the floor where some
  camera of the path looks, at least ``clearance_m`` from every camera position and never overlapping;
- every face carries a mip pyramid of an RGB texture tied to the face (texel ``(row, col)`` covers plane
  coordinates ``v, s`` in metres along the face's ``v`` and ``u`` axes), made from real TUM colour frames
  or procedural patterns, with the light of two ceiling lamps baked in.

The layout is :mod:`paper_repro.synth.layout`; textures and lighting are :mod:`paper_repro.synth.textures`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from paper_repro.config import SynthConfig, SynthSceneConfig
from paper_repro.synth.layout import Box, _draw, _layout, _visible_faces
from paper_repro.synth.plan import STREAM_SCENE
from paper_repro.synth.textures import (
    MAX_TEXTURE_PX,
    _lighting,
    _mip_pyramid,
    _orient_photo,
    _photo_texture,
    _procedural,
)
from paper_repro.tum.files import Trajectory
from paper_repro.tum.sequences import CAMERAS, Camera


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


def scene_for(
    trajectory: Trajectory, camera: str, config: SynthConfig, photos: Sequence[np.ndarray], seed: int
) -> Scene:
    """The scene :func:`synthesize_sequence` would build around the whole of ``trajectory`` (for tests, tools)."""
    poses = trajectory.poses
    return build_scene(
        poses[:, :3, 3],
        poses[:, :3, :3],
        CAMERAS[camera],
        photos,
        config.scene,
        np.random.default_rng([seed, STREAM_SCENE]),
    )
