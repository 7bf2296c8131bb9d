"""Synthetic TUM-format RGB-D sequences rendered along real TUM ground-truth trajectories (the embedded default).

The pipeline, one module per step, each pure and seeded except the writer:

- :mod:`~paper_repro.synth.plan`: colour and depth stamps on a ``rate_hz`` grid (with ~1 ms jitter, depth a
  few ms after colour, as TUM's Kinect recordings have them) and the ground truth interpolated at each;
- :mod:`~paper_repro.synth.layout`: a room with furniture around the span's camera path;
- :mod:`~paper_repro.synth.textures`: procedural or photo textures with baked lighting, as mip pyramids, the
  photos from the texture pool of the sequence's role (:mod:`paper_repro.texture_pools`);
- :mod:`~paper_repro.synth.scene`: the :class:`Scene` the two make, drawn from the seed;
- :mod:`~paper_repro.synth.render`: exact ideal depth and colour through a pinhole camera;
- :mod:`~paper_repro.synth.sensor`: the Kinect-like sensor model;
- :mod:`~paper_repro.synth.frames`: rendering and PNG encoding of every frame, in forked workers;
- :mod:`~paper_repro.synth.writer`: one sequence folder in TUM's layout, written atomically and reused when
  its ``synth.json`` records the same parameters;
- :mod:`~paper_repro.synth.experiment`: every sequence of ``synth.sequences``, its real trajectory found by
  :class:`paper_repro.tum.trajectories.TrajectoryLookup` (``tum:<id>``: a local mirror, the kit's copy or a
  fetched copy, sha256-pinned);
- :mod:`~paper_repro.synth.benchmark`: renderer throughput for ``make bench``.

The camera is an ideal pinhole with the named TUM camera's intrinsics and *no lens distortion* (real
fr1 and fr2 images are distorted; their coefficients are in :data:`paper_repro.tum.sequences.CAMERAS`).
Every random draw comes from ``np.random.default_rng([seed, stream, frame])``, so the output does not
depend on how frames are split across worker processes: the same seed gives the same bytes.
"""

from paper_repro.synth.benchmark import render_benchmark
from paper_repro.synth.experiment import sequence_seed, synth_inputs, synthesize_experiment
from paper_repro.synth.frames import FrameJob, frame_file, render_frame_pngs, render_frames
from paper_repro.synth.plan import FramePlan, SynthError, plan_frames
from paper_repro.synth.scene import Scene, build_scene, scene_for
from paper_repro.synth.textures import TexturePhotos, load_texture_photos
from paper_repro.synth.writer import RENDERER_VERSION, SynthResult, synthesize_sequence
from paper_repro.texture_pools import load_texture_pool, load_texture_pools

__all__ = [
    "RENDERER_VERSION",
    "FrameJob",
    "FramePlan",
    "Scene",
    "SynthError",
    "SynthResult",
    "TexturePhotos",
    "build_scene",
    "frame_file",
    "load_texture_photos",
    "load_texture_pool",
    "load_texture_pools",
    "plan_frames",
    "render_benchmark",
    "render_frame_pngs",
    "render_frames",
    "scene_for",
    "sequence_seed",
    "synth_inputs",
    "synthesize_experiment",
    "synthesize_sequence",
]
