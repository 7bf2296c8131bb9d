"""The schema of ``[synth]``: the synthetic sequences, the rooms drawn around them and the sensor model, the
generated motions and the texture pools (offered by :mod:`paper_repro.config`; the rules of
:mod:`~paper_repro.config.schema` hold here: names and types only, every value in ``experiments/base.toml``).
"""

from __future__ import annotations

import dataclasses

from paper_repro.config.choices import CameraName, MotionKind, Role


@dataclasses.dataclass(frozen=True)
class SynthSequenceConfig:
    name: str  # folder name under synth.root
    trajectory: str  # a real TUM groundtruth.txt
    camera: CameraName
    start_s: float  # offset into the trajectory
    duration_s: float
    role: Role
    # The TUM sequence whose real trajectory this one follows (its Table II row quotes the paper's TUM numbers
    # beside the synthetic measurement); empty for none
    follows: str = ""


@dataclasses.dataclass(frozen=True)
class SynthSceneConfig:
    """The room and furniture drawn around a trajectory ([min, max] pairs are uniform ranges)."""

    room_margin_m: tuple[float, ...]  # [min, max] gap from the trajectory's bounding box to each wall
    floor_below_m: tuple[float, ...]  # [min, max] floor height below the lowest camera position
    ceiling_above_m: tuple[float, ...]  # [min, max] ceiling height above the highest camera position
    min_room_height_m: float
    n_desks: int
    n_shelves: int
    n_boxes: int  # on the floor or on desks
    clearance_m: float  # furniture keeps at least this distance from every camera position
    furniture_distance_m: tuple[float, ...]  # [min, max] distance along a view ray where furniture is put
    texel_m: float  # finest texture resolution on a surface
    photo_tile_m: tuple[float, ...]  # [min, max] width one pool image covers on a surface
    photo_fraction: float  # share of surfaces textured with images of the room's texture pool (the rest procedural)
    ambient: float  # light baked into textures: ambient share, the rest from ceiling lights
    mip_bias: float  # texture level offset (+1 = one octave blurrier than the pixel footprint)


@dataclasses.dataclass(frozen=True)
class SynthSensorConfig:
    """The Kinect-like sensor model applied to the ideal renders."""

    depth_min_m: float  # no measurement closer than this
    depth_max_m: float  # ... or farther than this
    focal_baseline_px_m: float  # IR focal length (px) x projector baseline (m): depth = this / disparity
    disparity_sigma_px: float  # disparity noise; depth noise grows with depth squared
    disparity_step_px: float  # disparity quantisation (Kinect: 1/8 px sub-pixel steps)
    edge_jump_rel: float  # neighbouring depths differing by more than this fraction form a discontinuity
    edge_hole_px: int  # every pixel within this distance of a discontinuity has no measurement
    edge_dropout_px: int  # ... and within this distance, pixels drop out at random
    edge_dropout_prob: float
    depth_offset_s: tuple[float, ...]  # [min, max] depth stamp minus colour stamp
    stamp_jitter_s: float  # colour stamps deviate from the regular grid by up to this
    rgb_noise_sigma: float  # Gaussian colour noise, in 8-bit levels
    rgb_blur_sigma_px: float  # optical blur of the colour image


@dataclasses.dataclass(frozen=True)
class MotionConfig:
    """A generated camera trajectory (paper_repro.motion), written to ``<root>/motions/<name>-groundtruth.txt``."""

    name: str
    kind: MotionKind
    duration_s: float
    speed_m_s: float  # median speed
    turn_rate_deg_s: float  # median turn rate
    seed: int  # the draw; also sets the first stamp (2e9 + 1000 seed s), so no two motions share a stamp


@dataclasses.dataclass(frozen=True)
class SynthTexturePoolsConfig:
    """Image ids of the disjoint pools that texture training, validation and test rooms (paper_repro.texture_pools):
    ``skimage:NAME`` (bundled with scikit-image), ``tum:PATTERN`` (a glob under synth.textures, an opt-in that
    ``paper-repro check`` refuses for frames of test sequences) or ``file:PATH``."""

    train: tuple[str, ...]
    validation: tuple[str, ...]
    test: tuple[str, ...]


def legacy_texture_pools() -> SynthTexturePoolsConfig:
    # What resolved configs written before [synth.texture_pools] existed load with (paper_repro.config.added): every
    # room was textured from every TUM frame under synth.textures, test-sequence frames included (check refuses it).
    every_frame = ("tum:*/rgb/*.png",)
    return SynthTexturePoolsConfig(every_frame, every_frame, every_frame)


@dataclasses.dataclass(frozen=True)
class SynthConfig:
    root: str
    rate_hz: float
    seed: int
    textures: str  # folder searched by the tum: ids of texture_pools (TUM colour frames, */rgb/*.png)
    max_gap_s: float  # a ground-truth gap longer than this inside a requested span is an error
    workers: int  # processes rendering and encoding frames
    png_compression: int  # zlib level of the written PNGs (1 = fast)
    scene: SynthSceneConfig
    sensor: SynthSensorConfig
    sequences: tuple[SynthSequenceConfig, ...]
    motions: tuple[MotionConfig, ...]
    # The pool of each role: a sequence's room is textured from the pool of its role (synth.sequences[].role).
    texture_pools: SynthTexturePoolsConfig
