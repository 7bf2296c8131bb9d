"""Samples for the networks, in four layers, each importing only the ones above it:

- :mod:`~paper_repro.data.samples`: the 10 Hz frames of a sequence folder, its frame pairs, relative-pose targets
  and IMU windows (pure numpy over the TUM files);
- :mod:`~paper_repro.data.windows`: pure window indexing (training windows, per-epoch orders);
- :mod:`~paper_repro.data.frame_cache`: the on-disk cache of preprocessed frames;
- :mod:`~paper_repro.data.augment`: augmentation of one training window;
- :mod:`~paper_repro.data.dataset`: window arrays and the input statistics;
- :mod:`~paper_repro.data.pipeline`: the tf.data edge (batches in a fixed order; imported on its own, for TensorFlow).
"""

from paper_repro.data.augment import augment_window
from paper_repro.data.dataset import WindowSource, input_statistics
from paper_repro.data.frame_cache import (
    CACHE_VERSION,
    TUM_FRAME_SIZE,
    FrameCache,
    Preprocessing,
    build_frame_cache,
    check_frame_size,
    frame_cache_of,
    frames_offset,
    png_size,
    preprocess_depth_units,
    preprocess_rgb,
    training_frame_cache,
)
from paper_repro.data.samples import (
    PredictionSamples,
    SequenceFrames,
    SequenceSamples,
    load_prediction_samples,
    load_sequence_frames,
    load_sequence_samples,
    load_split_samples,
    read_sequence_imu,
    select_frames,
)
from paper_repro.data.windows import epoch_orders, training_windows

__all__ = [
    "CACHE_VERSION",
    "TUM_FRAME_SIZE",
    "FrameCache",
    "PredictionSamples",
    "Preprocessing",
    "SequenceFrames",
    "SequenceSamples",
    "WindowSource",
    "augment_window",
    "build_frame_cache",
    "check_frame_size",
    "epoch_orders",
    "frame_cache_of",
    "frames_offset",
    "input_statistics",
    "load_prediction_samples",
    "load_sequence_frames",
    "load_sequence_samples",
    "load_split_samples",
    "png_size",
    "preprocess_depth_units",
    "preprocess_rgb",
    "read_sequence_imu",
    "select_frames",
    "training_frame_cache",
    "training_windows",
]
