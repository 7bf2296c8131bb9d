"""The registered method variants, in order, and the questions the core asks them.

The order is registration order (:mod:`paper_repro.variants` registers the kit's own): it is the order of the
variants' lines at the end of Table II's deviations and the order their hooks run in. A test (or a project outside
the kit) may :func:`register` one more and :func:`unregister` it again.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping
from typing import TYPE_CHECKING

from paper_repro.errors import PaperReproError
from paper_repro.variants.base import Deviation, Variant

if TYPE_CHECKING:
    from paper_repro.config import ExperimentConfig

_REGISTRY: dict[str, Variant] = {}


def register(variant: Variant) -> Variant:
    """Add ``variant`` after those registered (an error where its name or a setting is taken)."""
    if not variant.name or variant.name in _REGISTRY:
        raise PaperReproError(f"variant {variant.name!r}: no name, or one registered already")
    taken = {k for v in _REGISTRY.values() for k in v.config_keys} & set(variant.config_keys)
    if taken:
        raise PaperReproError(f"variant {variant.name!r}: {', '.join(sorted(taken))} belong to another variant")
    _REGISTRY[variant.name] = variant
    return variant


def unregister(name: str) -> None:
    del _REGISTRY[name]


def variants() -> tuple[Variant, ...]:
    """Every registered variant, in order."""
    return tuple(_REGISTRY.values())


def variant(name: str) -> Variant:
    return _REGISTRY[name]


def active_variants(cfg: ExperimentConfig, modality: str | None = None) -> Iterator[Variant]:
    """The variants ``cfg`` selects (that apply to ``modality``'s network, where given), in order."""
    for v in _REGISTRY.values():
        if v.active(cfg) and (modality is None or modality in v.networks(cfg)):
            yield v


def config_keys() -> frozenset[str]:
    """Every setting a variant owns."""
    return frozenset(k for v in _REGISTRY.values() for k in v.config_keys)


def deviations(core: tuple[Deviation, ...]) -> tuple[Deviation, ...]:
    """``core`` (the deviations that are no variant's) with each variant's line after the one it names, or at the
    end, in registration order."""
    out = list(core)
    for v in _REGISTRY.values():
        d = v.deviation
        keys = [e.key for e in out]
        out.insert(keys.index(d.after) + 1 if d.after is not None else len(out), d)
    return tuple(out)


def training_key(cfg: ExperimentConfig, modality: str | None, settings: dict, resolved: Mapping) -> dict:
    """``settings`` with every variant's part of the run's training key (:meth:`Variant.training_key`)."""
    for v in _REGISTRY.values():
        v.training_key(cfg, modality, settings, resolved)
    return settings


def frame_step(cfg: ExperimentConfig, seed: int) -> Callable[[int], int] | None:
    """The training windows' frame step (from the one active variant that draws it), or None."""
    drawn = [f for v in active_variants(cfg) if (f := v.frame_step(cfg, seed)) is not None]
    if len(drawn) > 1:
        raise PaperReproError("more than one active variant draws the training windows' frame step")
    return drawn[0] if drawn else None


def start_network(cfg: ExperimentConfig, model, modality: str) -> list[str]:
    """Each active variant's start of ``modality``'s weights; what they did, for the log."""
    return [m for v in active_variants(cfg, modality) if (m := v.start_network(cfg, model, modality)) is not None]


def encoder_sources(cfg: ExperimentConfig, modality: str, sources: dict[str, str]) -> dict[str, str]:
    """The paper's ``sources`` of ``modality``'s encoders, as the active variants change them, in order."""
    for v in active_variants(cfg, modality):
        sources = v.encoder_sources(cfg, modality, sources)
    return sources


def pose_sources(cfg: ExperimentConfig, modality: str) -> list[tuple[str, str]]:
    """(trained network, why) of each active variant that starts ``modality``'s pose LSTM and head."""
    return [s for v in active_variants(cfg, modality) if (s := v.pose_source(cfg, modality)) is not None]


def loss_options(cfg: ExperimentConfig, modality: str, stats: Mapping) -> dict:
    """The pose loss's keyword arguments from the active variants of ``modality``'s network."""
    options: dict = {}
    for v in active_variants(cfg, modality):
        options.update(v.loss_options(cfg, stats))
    return options
