"""The record the validation probes in ``tools/`` share: a header naming the experiment, its data and the machine,
and one JSON file written whole.

The probes score variants of a stage (OpenCV's odometry at the networks' size) on validation sequences with
:func:`paper_repro.scoring.motion_scores.trajectory_scores`; this is the part around that which each of them repeats.
"""

from __future__ import annotations

import json
from pathlib import Path

from paper_repro.atomic import atomic_write_text

MACHINE_KEYS = ("cpu", "cores", "cpu_features")  # what a probe's timings need beside them


def probe_report(experiment, cfg, machine: dict, *, per_sequence: bool = True, **fields) -> dict:
    """A probe's record before any sequence: the experiment file, its data source (synthetic or TUM), ``fields``,
    the machine (``paper_repro.bench.machine.machine_info()``'s CPU, cores and features: timings are that CPU's;
    passed in, as the core does not import the bench) and, for a probe that scores sequences (``per_sequence``),
    an empty ``sequences`` to fill. A timing of one sequence passes ``per_sequence=False`` and names it in ``fields``.
    """
    report = {
        "experiment": str(experiment),
        "data_source": cfg.data.source,
        **fields,
        "machine": {k: machine[k] for k in MACHINE_KEYS},
    }
    if per_sequence:
        report["sequences"] = {}
    return report


def write_report(out_dir: Path, filename: str, report: dict) -> Path:
    """``report`` as ``out_dir/filename``, written whole (a reader never sees half a file)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / filename
    atomic_write_text(path, json.dumps(report, indent=1) + "\n")
    return path
