"""The ``metrics.json`` record that ``evaluate-all`` writes (:mod:`paper_repro.report.metrics`): its version and
its reader.

Apart from the evaluation so that its readers (Table II, Figure 5's median seed, the check) need neither evo
nor SciPy to open it.
"""

from __future__ import annotations

import json
from pathlib import Path

from paper_repro.errors import PaperReproError

METRICS_VERSION = 1


def read_metrics(path: Path) -> dict:
    try:
        record = json.loads(Path(path).read_text())
    except FileNotFoundError:
        raise PaperReproError(f"{path}: not found; run `paper-repro evaluate-all` (make evaluate-all) first") from None
    except json.JSONDecodeError as e:
        raise PaperReproError(f"{path}:{e.lineno}: not valid JSON ({e.msg})") from None
    if record.get("version") != METRICS_VERSION or "entries" not in record:
        raise PaperReproError(f"{path}: expected a metrics.json of version {METRICS_VERSION} with 'entries'")
    return record
