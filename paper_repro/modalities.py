"""The model variants and the inputs each reads. Kept free of TensorFlow so the CLI and data code can import it.

``rgb``, ``depth`` and ``imu`` are the single-modality models the paper trains first; ``fused`` is the
paper's model (all three encoders' features concatenated into one pose LSTM); ``rgbd`` is the ablation
without the IMU.
"""

from __future__ import annotations

from paper_repro.errors import PaperReproError

MODALITIES: tuple[str, ...] = ("rgb", "depth", "imu", "rgbd", "fused")

# Input names, which are also the keys of the input dictionary a model takes.
MODALITY_INPUTS: dict[str, tuple[str, ...]] = {
    "rgb": ("rgb",),
    "depth": ("depth",),
    "imu": ("imu",),
    "rgbd": ("rgb", "depth"),
    "fused": ("rgb", "depth", "imu"),
}


def check_modality(modality: str) -> None:
    """Raise a clear error for a name that is not one of :data:`MODALITIES`."""
    if modality not in MODALITIES:
        raise PaperReproError(f"unknown modality {modality!r}; expected one of: {', '.join(MODALITIES)}")


def network_inputs(modality: str) -> tuple[str, ...]:
    """The input names of ``modality``'s network (checked to be one of :data:`MODALITIES`)."""
    check_modality(modality)
    return MODALITY_INPUTS[modality]
