"""Config keys the kit no longer has: the network variants removed by issue 41, and what each left behind.

Every learned network is the paper's since issue 38 (no classical input, no residual base, no gate), so the
variants that fed one a classical part were removed from the networks: the RGB network on DIS optical flow
(``data.rgb_input = "flow"`` and its ``data.flow_*``), the rgbd and fused networks correcting a least-squares
motion prior (``model.motion_prior = "flow_depth"`` and its ``model.prior_*``), and the fused network's gyro gate
on that prior (``model.prior_gyro_gate_deg``). The classical solver and its gate are the baselines ``paper-repro
baseline flow_depth | flow_depth_gyro`` (``[baseline]``, :mod:`paper_repro.baselines`); the variants are in git
history before commit :data:`REMOVED_IN`.

A config that sets a removed key is refused with a :class:`~paper_repro.errors.ConfigError` saying so
(:func:`drop_removed_keys`), except where a resolved ``config.toml`` a run wrote before the removal holds it at its
neutral value (the paper's, the only behaviour left): such a file loads, its removed keys dropped. Old configs read
as plain mappings (a run's ``config.toml`` beside its network) are told apart by :func:`classical_parts`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

from paper_repro.errors import ConfigError

REMOVED_IN = "issue 41"  # where the variants went; git history before it holds them


@dataclasses.dataclass(frozen=True)
class RemovedVariant:
    """A network variant removed from the kit: its switch key, the neutral value that meant the paper's network, the
    keys that only configured it, the inputs of the networks it acted on, and what it was."""

    section: str  # "data" or "model"
    switch: str  # the key that turned it on
    neutral: Any  # the value that left it off
    settings: tuple[str, ...]  # its own settings, inert while it was off
    acts_on: frozenset[str]  # it changed a network that reads all of these inputs
    what: str  # what a network got from it (Table II, the honest-columns check)
    instead: str  # where its classical part lives now

    def describe(self, value: Any) -> str:
        shown = f'"{value}"' if isinstance(value, str) else f"{value:g}" if isinstance(value, float) else f"{value}"
        return f"{self.section}.{self.switch} = {shown}: {self.what}"


REMOVED_VARIANTS: tuple[RemovedVariant, ...] = (
    RemovedVariant(
        "data",
        "rgb_input",
        "frames",
        ("flow_preset", "flow_finest_scale", "flow_gradient_iterations", "flow_refinement_iterations"),
        frozenset({"rgb"}),
        "the RGB CNN sees DIS optical flow, not the two frames",
        "the RGB network reads the two frames (the paper); DIS flow is the flow-depth baselines' ([baseline] flow_*)",
    ),
    RemovedVariant(
        "model",
        "motion_prior",
        "none",
        (
            "prior_min_depth_m",
            "prior_border_px",
            "prior_reweights",
            "prior_residual_floor_px",
            "prior_iterations",
            "prior_warps",
            "prior_warp_finest_scale",
        ),
        frozenset({"rgb", "depth"}),
        "the network corrects a least-squares motion from flow and depth",
        "the least-squares solver is the classical baseline `paper-repro baseline flow_depth` ([baseline] prior_*)",
    ),
    RemovedVariant(
        "model",
        "prior_gyro_gate_deg",
        0.0,
        (),
        frozenset({"rgb", "depth", "imu"}),
        "that motion goes through the gyro gate",
        "the gate is the classical baseline `paper-repro baseline flow_depth_gyro` ([baseline] gyro_gate_deg)",
    ),
)


def _is_neutral(variant: RemovedVariant, value: Any) -> bool:
    if isinstance(variant.neutral, float):
        return isinstance(value, int | float) and not isinstance(value, bool) and float(value) == variant.neutral
    return value == variant.neutral


def _refusal(variant: RemovedVariant, key: str, value: Any) -> str:
    switch = f"{variant.section}.{variant.switch}"
    what = "was removed" if key == variant.switch else f"configured {switch}, which was removed"
    return (
        f"{variant.section}.{key} {what} ({REMOVED_IN}: every learned network is the paper's, with no classical "
        f"input); {variant.instead}; the network variant is in git history. Received: {variant.section}.{key} = "
        f"{value!r}"
    )


def drop_removed_keys(tables: dict, path: Any, *, resolved: bool) -> dict:
    """``tables`` (one config file's, or ``--set``'s) without the removed keys, or a :class:`ConfigError` naming
    the first it sets. Only a ``resolved`` config (written by the kit) keeps loading with them, and only where its
    variant is at the neutral value (then its settings were inert too)."""
    out = dict(tables)
    for variant in REMOVED_VARIANTS:
        section = out.get(variant.section)
        if not isinstance(section, dict):
            continue
        keys = [k for k in (variant.switch, *variant.settings) if k in section]
        if not keys:
            continue
        neutral = _is_neutral(variant, section.get(variant.switch, variant.neutral))
        if not (resolved and neutral):
            key = variant.switch if variant.switch in keys and not neutral else keys[0]
            raise ConfigError(path, _refusal(variant, key, section[key]))
        out[variant.section] = {k: v for k, v in section.items() if k not in keys}
    return out


def classical_parts(config: Mapping, inputs: set[str] | None = None) -> list[str]:
    """One line per removed variant a config mapping turns on (a resolved ``config.toml`` of before the removal,
    parsed as it is) for a network reading ``inputs`` (None: any network): what that network got from it. A
    config the kit loads has none; keys missing from a config are the paper's."""
    out = []
    for variant in REMOVED_VARIANTS:
        section = config.get(variant.section, {}) or {}
        value = section.get(variant.switch, variant.neutral)
        if _is_neutral(variant, value):
            continue
        if inputs is None or variant.acts_on <= inputs:
            out.append(variant.describe(value))
    return out
