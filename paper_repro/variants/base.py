"""What a method variant declares: a :class:`Variant` (its hooks, each a no-op here) and its Table II line.

A variant is a deviation from the paper's method that a profile selects. Its module (one per variant in this package)
subclasses :class:`Variant` and overrides the hooks it needs; the core asks :mod:`paper_repro.variants.registry`
and never branches on a variant's name. Nothing here imports the config or TensorFlow: the config's deviations list
(:mod:`paper_repro.config.deviations`) reads the registry, and light commands import it.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # the config sits above this package
    from paper_repro.config import ExperimentConfig


class Shown(str):
    """A value shown as it is in Table II (not quoted as a TOML string)."""


@dataclasses.dataclass(frozen=True)
class Deviation:
    """One line of Table II's deviations (:func:`paper_repro.config.method_deviations`)."""

    key: str  # the setting(s), as a reader finds them in the config
    value: Callable[[ExperimentConfig], Any]  # its value in an experiment; the paper profile's is the reference
    text: str  # what it means; "{paper}" is the paper profile's value
    after: str | None = None  # a variant's line: the key of the line it follows in Table II (None: after all)


class Variant:
    """A method variant: its settings, its Table II line, and its hooks into training (each a no-op here).

    ``config_keys`` are the dotted settings it owns (the core reads none of them). ``active`` says whether an
    experiment selects it, ``networks`` which networks (modalities) it then applies to.
    """

    name: str = ""
    config_keys: tuple[str, ...] = ()
    deviation: Deviation

    def active(self, cfg: ExperimentConfig) -> bool:
        """Whether ``cfg`` selects this variant."""
        raise NotImplementedError

    def networks(self, cfg: ExperimentConfig) -> tuple[str, ...]:
        """The networks (modalities) it applies to where active."""
        raise NotImplementedError

    def applies_to(self, cfg: ExperimentConfig, modality: str) -> bool:
        return self.active(cfg) and modality in self.networks(cfg)

    # The run's training key (paper_repro.train.run_folder.training_settings): the settings a run is trained with,
    # which a resumed or skipped run must match. Called for every registered variant, active or not.
    def training_key(self, cfg: ExperimentConfig, modality: str | None, settings: dict, resolved: Mapping) -> None:
        """Add this variant's part to ``settings`` (or drop what ``modality``'s training does not read);
        ``resolved`` is the whole resolved config as a dict."""

    # Per frame pair: the frame step of each training window (only where active).
    def frame_step(self, cfg: ExperimentConfig, seed: int) -> Callable[[int], int] | None:
        """A window's frame step from its augmentation key, or None (consecutive frames)."""
        return None

    # The network's start (only where active), in this order: start_network, encoder_sources, pose_source.
    def start_network(self, cfg: ExperimentConfig, model, modality: str) -> str | None:
        """Set some of ``modality``'s freshly built weights; what it did, for the log, or None."""
        return None

    def encoder_sources(self, cfg: ExperimentConfig, modality: str, sources: dict[str, str]) -> dict[str, str]:
        """Each encoder of ``modality`` -> the trained network it starts from, given the sources before this
        variant (the paper's procedure, as changed by the variants registered earlier)."""
        return sources

    def pose_source(self, cfg: ExperimentConfig, modality: str) -> tuple[str, str] | None:
        """(trained network, why) whose pose LSTM and head start ``modality``'s, or None."""
        return None

    # The loss (only where active).
    def loss_options(self, cfg: ExperimentConfig, stats: Mapping) -> dict:
        """Keyword arguments of the pose loss, from the training windows' statistics ``stats``."""
        return {}
