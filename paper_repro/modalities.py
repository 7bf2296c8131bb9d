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


MOTION_PRIORS: tuple[str, ...] = ("none", "flow_depth")  # model.motion_prior
PRIOR_INPUT = "prior"  # read beside the modality's inputs by a network with a motion prior: (T, 6) per pair


def network_inputs(modality: str, motion_prior: str = "none") -> tuple[str, ...]:
    """The input names of ``modality``'s network under ``model.motion_prior``: the modality's, and
    ``"prior"`` for a network that reads flow and depth and corrects the motion solved from them (rgbd, fused)."""
    check_modality(modality)
    inputs = MODALITY_INPUTS[modality]
    if motion_prior != "none" and {"rgb", "depth"} <= set(inputs):
        return (*inputs, PRIOR_INPUT)
    return inputs


def gate_applies(modality: str, motion_prior: str) -> bool:
    """Whether ``model.prior_gyro_gate_deg`` acts on ``modality``'s network: one that reads a motion prior and
    the IMU (fused)."""
    inputs = network_inputs(modality, motion_prior)
    return PRIOR_INPUT in inputs and "imu" in inputs
