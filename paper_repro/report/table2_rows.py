"""The rows of Table II (:mod:`paper_repro.report.table2`) from ``metrics.json``: its columns in their groups, one
row per (split, test sequence) with the quoted values and the measured summaries, and the text of a cell, of a
quoted column's footnotes and of the data source, which the md, csv and tex share.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np

from paper_repro.errors import PaperReproError
from paper_repro.methods import BASELINE_TITLES, GROUPS, LEARNED_TITLES, methods_record
from paper_repro.paths import calibrated_method
from paper_repro.report.quoted import PAPER_ROWS, QUOTED_ATE_RMSE_M, QUOTED_MISMATCHES, QUOTED_SOURCES
from paper_repro.tum.sequences import get_sequence

# (metrics.json method, column title): the networks, then the baselines
LEARNED_COLUMNS = list(LEARNED_TITLES.items())
BASELINE_COLUMNS = list(BASELINE_TITLES.items())
MEASURED_COLUMNS = [*LEARNED_COLUMNS, *BASELINE_COLUMNS]
LEARNED = tuple(m for m, _ in LEARNED_COLUMNS)
QUOTED_COLUMNS = list(QUOTED_ATE_RMSE_M)
# A network's calibrated trajectory (paper_repro.scoring.gains; a deviation), shown only where metrics.json has one.
CALIBRATED_COLUMNS = [(calibrated_method(m), f"{t}, gains fitted on validation") for m, t in LEARNED_COLUMNS]
_ORDER = [m for m, _ in [*LEARNED_COLUMNS, *CALIBRATED_COLUMNS, *BASELINE_COLUMNS]]


def _resolved_config(record: dict) -> dict | None:
    """The resolved config a record names (``config``), parsed, or None where it cannot be read."""
    path = record.get("config")
    try:
        return tomllib.loads(Path(path).read_text()) if path else None
    except (OSError, tomllib.TOMLDecodeError):
        return None


def method_info(record: dict) -> dict[str, dict]:
    """What each measured method of ``record`` is (title, group, classical parts): metrics.json's ``methods``, or
    for a record written before it existed, what the resolved config it names says (no network is called learned
    when that cannot be read)."""
    methods = list(dict.fromkeys(e["method"] for e in record["entries"]))
    known = record.get("methods")
    if known is None or any(m not in known for m in methods):
        known = {**methods_record(methods, _resolved_config(record)), **(known or {})}
    return {m: known[m] for m in methods}


def _columns(record: dict) -> list[tuple[str, str, str]]:
    """(method, title, group) of every measured column, by group (:data:`paper_repro.methods.GROUPS`), then in the
    kit's order of methods."""
    info = method_info(record)
    rank = {m: k for k, m in enumerate(_ORDER)}
    columns = [(m, i["title"], i["group"]) for m, i in info.items()]
    return sorted(columns, key=lambda c: (GROUPS.index(c[2]), rank.get(c[0], len(rank)), c[0]))


def columns_of(rows: list[dict]) -> list[tuple[str, str]]:
    """The measured columns a table shows, (method, title), in their groups' order."""
    return [(m, t) for m, t, _ in rows[0]["columns"]]


def column_groups(rows: list[dict]) -> list[tuple[str, list[tuple[str, str]]]]:
    """(group, its columns) of the measured columns, in order, for groups that have any."""
    out: list[tuple[str, list[tuple[str, str]]]] = []
    for m, t, g in rows[0]["columns"]:
        if not out or out[-1][0] != g:
            out.append((g, []))
        out[-1][1].append((m, t))
    return out


def _row_label(split: str, sequence: str, source: str, follows: str | None = None) -> str:
    if source == "synthetic":
        if follows in PAPER_ROWS:
            return f"{sequence} (synthetic, along TUM {PAPER_ROWS[follows]}'s trajectory; split {split})"
        return f"{sequence} (synthetic, split {split})"
    try:
        short = get_sequence(sequence).short_name
    except PaperReproError:
        short = sequence
    return f"{short} (TUM, split {split})"


def build_rows(record: dict) -> list[dict]:
    """One dict per (split, test sequence): quoted values and measured summaries (median, min, max, n)."""
    sources = {e["data_source"] for e in record["entries"]}
    if len(sources) != 1:
        raise PaperReproError(f"metrics.json mixes data sources {sorted(sources)}; a table holds one")
    source = sources.pop()
    keys = list(dict.fromkeys((e["split"], e["sequence"]) for e in record["entries"]))
    columns = _columns(record)
    methods = list(dict.fromkeys([*_ORDER, *(m for m, _, _ in columns)]))
    rows = []
    follows = {(e["split"], e["sequence"]): e.get("follows") for e in record["entries"]}
    for split, sequence in keys:
        # The paper's row: the TUM sequence itself, or the one whose trajectory a synthetic sequence follows.
        paper_row = sequence if source == "tum" else follows[(split, sequence)]
        row: dict = {
            "split": split,
            "sequence": sequence,
            "data_source": source,
            "paper_row": paper_row,
            "label": _row_label(split, sequence, source, follows[(split, sequence)]),
            "columns": columns,
            "classical_inputs": {m: i.get("classical_inputs", []) for m, i in method_info(record).items()},
        }
        for col in QUOTED_COLUMNS:
            row[f"quoted:{col}"] = QUOTED_ATE_RMSE_M[col].get(paper_row) if paper_row else None
        for method in methods:
            values = [
                e["ate_rmse_m"]
                for e in record["entries"]
                if e["split"] == split and e["sequence"] == sequence and e["method"] == method
            ]
            row[method] = (
                {
                    "median": float(np.median(values)),
                    "min": float(min(values)),
                    "max": float(max(values)),
                    "n": len(values),
                }
                if values
                else None
            )
        rows.append(row)
    return rows


def method_info_of_rows(rows: list[dict]) -> dict[str, list[str]]:
    """method -> the classical parts of its network (metrics.json's ``methods``), as the rows carry them."""
    return rows[0].get("classical_inputs", {})


def value_text(value: float | None) -> str:
    return "–" if value is None else f"{value:.3f}"


def cell_text(summary: dict | None) -> str:
    if summary is None:
        return "–"
    if summary["n"] == 1:
        return f"{summary['median']:.3f}"
    return f"{summary['median']:.3f} [{summary['min']:.3f}–{summary['max']:.3f}]"


def footnotes(rows: list[dict]) -> list[str]:
    notes = [f"[q{k + 1}] {col}: {QUOTED_SOURCES[col]}" for k, col in enumerate(QUOTED_COLUMNS)]
    for col, sequence, text in QUOTED_MISMATCHES:
        notes.append(f"[{col}, {PAPER_ROWS.get(sequence, sequence)}] {text}")
    return notes


def source_text(source: str) -> str:
    return "synthetic sequences (the embedded default), not TUM" if source == "synthetic" else "TUM RGB-D"
