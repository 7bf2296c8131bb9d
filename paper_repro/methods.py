"""What each method of a Table II column, Figure 5 and a trajectory header is, and under which name it may appear.

A column with a learned name (fused, RGB-D, RGB, depth, IMU) is exactly the paper's network at the profile's size:
the two RGB frames stacked into the RGB CNN, late fusion, no classical motion as an input or as the base of a
residual, no gyro gate. A network whose config feeds it a classical part (DIS optical flow for the frames, the
flow-depth least-squares motion it corrects, the gyro gate on that motion) is a *deviation variant* and never takes
the learned group's place (:func:`is_pure_network`, :func:`method_group`). The classical baselines have names of
their own (:data:`BASELINE_TITLES`). Pure functions of a config mapping (a resolved ``config.toml`` as parsed, or
:func:`config_mapping` of an :class:`~paper_repro.config.ExperimentConfig`); no TensorFlow.
"""

from __future__ import annotations

import tomllib
from collections.abc import Mapping
from pathlib import Path

from paper_repro.config import config_to_dict
from paper_repro.config.removed import classical_parts
from paper_repro.modalities import network_inputs
from paper_repro.paths import method_modality

# (method, title): the networks, in Table II's order
LEARNED_TITLES: dict[str, str] = {
    "fused": "RGB-D + IMU (fused)",
    "rgb": "RGB only",
    "depth": "Depth only",
    "imu": "IMU only",
    "rgbd": "RGB-D",
}
# The baselines (paper_repro.baselines): classical methods and the trivial one, each under its own name
BASELINE_TITLES: dict[str, str] = {
    "opencv": "OpenCV RGB-D odometry (classical)",
    "flow_depth": "Flow-depth least squares (classical)",
    "flow_depth_gyro": "Flow-depth least squares + gyro gate (classical)",
    "zero": "Zero motion (no estimate)",
}
BASELINES: tuple[str, ...] = tuple(BASELINE_TITLES)
# What each baseline is, in one line (trajectory headers, table notes)
BASELINE_DESCRIPTIONS: dict[str, str] = {
    "opencv": "OpenCV's dense RGB-D odometry (cv2.Odometry, RGB_DEPTH) frame to frame; no learning",
    "flow_depth": (
        "each 10 Hz pair's motion solved by least squares from its DIS optical flow and the first frame's depth "
        "(Gauss-Newton on the exact rigid model, warp passes), chained; no learning"
    ),
    "flow_depth_gyro": (
        "flow_depth with each pair checked against the gyro (imu.txt): a pair turning more than the gate from the "
        "gyro's rotation takes the gyro's rotation and its neighbours' translation; no learning"
    ),
    "zero": "the identity at every frame: the trajectory of a method that learned nothing",
}

# Table II's column groups, in order
GROUP_QUOTED = "quoted from the paper"
GROUP_LEARNED = "learned (the paper's networks, this kit's size)"
GROUP_DEVIATION = "deviation variants (not the paper's networks)"
GROUP_CLASSICAL = "classical baselines"
GROUPS: tuple[str, ...] = (GROUP_QUOTED, GROUP_LEARNED, GROUP_DEVIATION, GROUP_CLASSICAL)


def config_mapping(cfg) -> dict:
    """An :class:`~paper_repro.config.ExperimentConfig` as the mapping a parsed resolved ``config.toml`` gives."""
    return config_to_dict(cfg)


def classical_inputs(config: Mapping, modality: str | None = None) -> list[str]:
    """The classical parts ``config`` feeds ``modality``'s network (any network's, for None), one line each. The kit
    builds none since issue 41 removed them; a network's resolved ``config.toml`` written before may still turn one
    on (DIS flow in place of the two frames, a least-squares motion to correct, the gyro gate on it:
    :func:`paper_repro.config.removed.classical_parts`). Keys missing from an older config are the paper's."""
    return classical_parts(config, None if modality is None else set(network_inputs(modality)))


def is_pure_network(config: Mapping, modality: str | None = None) -> bool:
    """Whether ``config`` builds ``modality``'s network (every network, for None) as the paper's: no classical input,
    no classical motion to correct, no gate (:func:`classical_inputs`)."""
    return not classical_inputs(config, modality)


def network_title(modality: str, pure: bool) -> str:
    """The column title of a network: its learned name if it is the paper's network, else a deviation variant's."""
    title = LEARNED_TITLES[modality]
    return title if pure else f"{title} on classical input (deviation)"


def method_title(method: str, config: Mapping | None = None) -> str:
    """The name a method appears under (Table II, Figure 5): a baseline's own, a network's by
    :func:`network_title` of ``config`` (None: unknown, so never the learned name), a calibrated one's with its
    gains named."""
    if method in BASELINE_TITLES:
        return BASELINE_TITLES[method]
    modality = method_modality(method)
    if modality not in LEARNED_TITLES:
        return method
    if config is None:
        title = f"{LEARNED_TITLES[modality]} (network config unknown)"
    else:
        title = network_title(modality, is_pure_network(config, modality))
    if modality != method:
        return f"{title.removesuffix(' (deviation)')}, gains fitted on validation (deviation)"
    return title


def method_group(method: str, config: Mapping | None = None) -> str:
    """The Table II group of a measured method: learned only for a paper's network (raw, not calibrated) whose
    ``config`` has no classical part; classical for the baselines; a deviation variant otherwise."""
    if method in BASELINE_TITLES:
        return GROUP_CLASSICAL
    modality = method_modality(method)
    if method == modality and modality in LEARNED_TITLES and config is not None and is_pure_network(config, modality):
        return GROUP_LEARNED
    return GROUP_DEVIATION


def methods_record(methods, config: Mapping | None) -> dict:
    """metrics.json's ``methods``: for each measured method its title, group and the classical parts of its network
    (``config``: the experiment's resolved config; None where it is not known, so no network is called learned)."""
    out = {}
    for method in methods:
        modality = method_modality(method)
        parts = classical_inputs(config, modality) if modality in LEARNED_TITLES and config is not None else []
        out[method] = {
            "title": method_title(method, config),
            "group": method_group(method, config),
            "classical_inputs": parts,
        }
    return out


def read_network_config(path) -> dict | None:
    """The resolved config at ``path`` (a ``config.toml`` beside a trained network), parsed; None where missing or
    unreadable."""
    try:
        return tomllib.loads(Path(path).read_text())
    except (OSError, tomllib.TOMLDecodeError):
        return None


def network_description(modality: str, config: Mapping | None) -> str:
    """One line for a trajectory header: what ``modality``'s network of ``config`` is, under its Table II name."""
    title = method_title(modality, config)
    if config is None:
        return f"{title}: its network's config is not known, so it is not shown as the paper's network"
    parts = classical_inputs(config, modality)
    if parts:
        return f"{title}: a deviation variant, not the paper's network ({'; '.join(parts)})"
    return (
        f"{title}: the paper's {modality} network at this profile's size, learned (no classical input: "
        "two RGB frames stacked where it reads RGB, no motion prior, no gate)"
    )
