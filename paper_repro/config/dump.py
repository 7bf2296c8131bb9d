"""Writing a config back: plain dictionaries for TOML or JSON, and the resolved ``config.toml`` of a run."""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path
from typing import Any

import tomli_w

from paper_repro.atomic import atomic_write_text
from paper_repro.config.schema import INTERNAL, ExperimentConfig


def config_to_dict(config: Any) -> dict:
    """A plain dictionary of a config dataclass (tuples become lists), ready for TOML or JSON."""

    def convert(v: Any) -> Any:
        if dataclasses.is_dataclass(v):
            return {f.name: convert(getattr(v, f.name)) for f in dataclasses.fields(v) if not f.metadata.get(INTERNAL)}
        if isinstance(v, dict):
            return {k: convert(x) for k, x in v.items()}
        if isinstance(v, tuple | list):
            return [convert(x) for x in v]
        return v

    return convert(config)


def dump_experiment(config: ExperimentConfig) -> str:
    """The resolved config as TOML text: loading it again gives an equal config."""

    def drop_none(v: Any) -> Any:
        if isinstance(v, dict):
            return {k: drop_none(x) for k, x in v.items() if x is not None}
        if isinstance(v, list):
            return [drop_none(x) for x in v]
        return v

    return tomli_w.dumps(drop_none(config_to_dict(config)))


RESOLVED_MARK = "# Resolved config of experiment "  # the first line of a resolved config.toml the kit wrote


def write_resolved(config: ExperimentConfig, path: str | os.PathLike) -> Path:
    """Write the resolved config to ``path`` (atomically), with a header naming the experiment."""

    header = f"{RESOLVED_MARK}{config.name!r}, written by paper_repro; loadable as an experiment.\n"
    return atomic_write_text(path, header + dump_experiment(config))
