"""Table II (ATE RMSE per test sequence) from ``metrics.json`` only -> ``table2.{md,csv,tex}``.

Columns, in groups (:mod:`paper_repro.methods`): the paper's numbers, quoted and marked so; the learned networks,
only where each is exactly the paper's network at the profile's size (the fused network, RGB-D + IMU, and the
ablations the paper's conclusion claims: RGB only, depth only, IMU only, RGB-D; median over seeds with the
min-max); deviation variants (a network fed a classical part, a calibrated network); the classical baselines
(OpenCV RGB-D odometry, flow-depth least squares with and without the gyro gate) and zero motion. Rows are the
experiment's test sequences; synthetic rows say so in their names, and a table holds one data source. The md, csv
and tex each carry the data source and the deviations of the learned columns from the paper's method.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from paper_repro.atomic import atomic_write_text
from paper_repro.errors import PaperReproError
from paper_repro.methods import BASELINE_DESCRIPTIONS, BASELINE_TITLES, GROUP_DEVIATION, GROUP_LEARNED, GROUP_QUOTED
from paper_repro.report.record import read_metrics

# The rows and the tex are written beside this module (table2_rows, table2_tex); build_rows, method_info and
# render_tex are imported from here too.
from paper_repro.report.table2_rows import (
    CALIBRATED_COLUMNS,
    LEARNED,
    LEARNED_COLUMNS,
    QUOTED_COLUMNS,
    build_rows,
    cell_text,
    column_groups,
    columns_of,
    footnotes,
    method_info_of_rows,
    source_text,
    value_text,
)
from paper_repro.report.table2_rows import method_info as method_info
from paper_repro.report.table2_tex import render_tex


def _header(title: str, group: str) -> str:
    return f"{title} (learned)" if group == GROUP_LEARNED else title


def _deviation_lines(record: dict) -> list[str]:
    """The paper's method choices the experiment departs from (metrics.json's ``deviations``), if any."""
    deviations = record.get("deviations") or []  # absent from records written before the key existed
    if not deviations:
        return []
    head = (
        "Deviations of the learned columns (and of the deviation variants) from the paper's method, against the "
        "paper's profile (`experiments/base.toml`; REPRODUCE.md section 7):"
    )
    return ["", head, ""] + [f"- `{d.split(': ', 1)[0]}`: {d.split(': ', 1)[1]}" for d in deviations]


def _calibration_lines(columns: list[tuple[str, str]]) -> list[str]:
    """What a calibrated column is, when the table has one."""
    if not any(m in dict(CALIBRATED_COLUMNS) for m, _ in columns):
        return []
    return [
        "",
        'Columns "gains fitted on validation" (a deviation; REPRODUCE.md section 7): the same networks, each '
        "component of their per-pair motion divided by its gain (the regression of the estimate on the true motion) "
        "fitted on the split's validation sequences, never the test ones (`calibration.json` beside each model).",
    ]


def _group_lines(rows: list[dict]) -> list[str]:
    """The column groups, and what each non-learned column is."""
    groups = [(GROUP_QUOTED, [(c, c) for c in QUOTED_COLUMNS]), *column_groups(rows)]
    lines = ["", "Column groups: " + "; ".join(f"**{g}**: {', '.join(t for _, t in cols)}" for g, cols in groups) + "."]
    info = {m: (t, g) for m, t, g in rows[0]["columns"]}
    baselines = [m for m in BASELINE_TITLES if m in info]
    if baselines:
        lines += ["", "Baselines (no learning):", ""]
        lines += [f"- {BASELINE_TITLES[m]}: {BASELINE_DESCRIPTIONS[m]}." for m in baselines]
    variants = [(m, t) for m, (t, g) in info.items() if g == GROUP_DEVIATION]
    if variants:
        parts = method_info_of_rows(rows)
        lines += [
            "",
            "Deviation variants (apart from the learned columns: not the paper's networks as it builds them):",
            "",
        ]
        calibrated = "its per-pair motion divided by gains fitted on validation"
        lines += [f"- {t}: {'; '.join(parts.get(m) or [calibrated])}." for m, t in variants]
    return lines


def render_markdown(record: dict, rows: list[dict], metrics_path: str) -> str:
    source = rows[0]["data_source"]
    columns = columns_of(rows)
    seeds = max((r[m]["n"] for r in rows for m in LEARNED if r[m]), default=0)
    head = ["Sequence"] + [f"{c} (quoted [q{k + 1}])" for k, c in enumerate(QUOTED_COLUMNS)]
    head += [_header(title, group) for _, title, group in rows[0]["columns"]]
    lines = [
        f"# Table II: ATE RMSE (m), experiment `{record['experiment']}`",
        "",
        f"Data: **{source_text(source)}**."
        + (
            " The quoted columns are the paper's numbers on the real TUM sequences; a synthetic row shows them"
            " only where it follows that sequence's real trajectory (same motion, rendered rooms), for scale, not as"
            " a like-for-like comparison."
            if source == "synthetic"
            else ""
        ),
        f"Measured columns: computed by this kit from the trajectory files listed in `{metrics_path}` "
        f"(TUM protocol: association within {record['max_diff_s']} s, rigid alignment without scale). "
        + (f"Networks: median over {seeds} seed(s) [min–max]." if seeds > 1 else "Networks: one seed each."),
        *_group_lines(rows),
        *_deviation_lines(record),
        *_calibration_lines(columns),
        "",
        "| " + " | ".join(head) + " |",
        "|" + "|".join(["---"] + ["---:"] * (len(head) - 1)) + "|",
    ]
    for r in rows:
        cells = [r["label"]] + [value_text(r[f"quoted:{c}"]) for c in QUOTED_COLUMNS]
        cells += [cell_text(r[m]) for m, _ in columns]
        lines.append("| " + " | ".join(cells) + " |")
    learned = [(m, t) for m, t, g in rows[0]["columns"] if g == GROUP_LEARNED]
    ranking = ranking_notes(rows, learned)
    if ranking:
        lines += [
            "",
            "Which learned network is best (lowest median ATE), and whether its seeds' range overlaps the others':",
            "",
        ]
        lines += [f"- {n}" for n in ranking]
    lines += ["", "Notes:", ""]
    lines += [f"- {n}" for n in footnotes(rows)]
    return "\n".join(lines) + "\n"


def ranking_notes(rows: list[dict], learned: list[tuple[str, str]] | None = None) -> list[str]:
    """Per row: the learned method of lowest median ATE, and which others it is separated from; ``learned``: the
    (method, title) of the learned columns (default: every network and calibrated network by its learned name).

    "Separated" means the seeds' [min, max] ranges do not overlap; only then does the table support a claim
    that one network beats another on that sequence. Rows with a single seed per method say so.
    """
    if learned is None:
        learned = [*LEARNED_COLUMNS, *CALIBRATED_COLUMNS]
    titles = dict(learned)
    notes = []
    for r in rows:
        have = [(m, r[m]) for m in titles if r.get(m)]
        if len(have) < 2:
            continue
        best, b = min(have, key=lambda x: x[1]["median"])
        separated = [titles[m] for m, v in have if m != best and v["min"] > b["max"]]
        overlapping = [titles[m] for m, v in have if m != best and v["min"] <= b["max"]]
        seeds = min(v["n"] for _, v in have)
        text = f"{r['sequence']}: {titles[best]} ({b['median']:.3f} m)"
        if seeds < 2:
            text += "; one seed per network, so no ranking is claimed"
        else:
            if separated:
                text += f"; its range lies below {', '.join(separated)}"
            if overlapping:
                text += f"; it overlaps {', '.join(overlapping)} (no claim either way)"
        zero = r.get("zero")
        if zero:
            worse = [titles[m] for m, v in have if v["max"] >= zero["median"]]
            text += (
                f"; every seed of every learned network beats zero motion ({zero['median']:.3f} m)"
                if not worse
                else f"; some seed of {', '.join(worse)} does not beat zero motion ({zero['median']:.3f} m)"
            )
        notes.append(text + ".")
    return notes


def table_frame(rows: list[dict]) -> pd.DataFrame:
    """One row per (split, test sequence): quoted values (m, NaN where the paper has none) and each measured
    method's median, min and max (m, formatted to 6 decimals; empty where not measured) and seed count."""
    quoted = [
        f"quoted_{c.lower().replace(' ', '_').replace('-', '').replace('(', '').replace(')', '')}_m"
        for c in QUOTED_COLUMNS
    ]
    records = []
    columns = columns_of(rows)
    for r in rows:
        record: dict = {"split": r["split"], "sequence": r["sequence"], "data_source": r["data_source"]}
        record.update({name: r[f"quoted:{c}"] for name, c in zip(quoted, QUOTED_COLUMNS, strict=True)})
        for m, _ in columns:
            s = r[m]
            record[f"{m}_median_m"] = "" if s is None else f"{s['median']:.6f}"
            record[f"{m}_min_m"] = "" if s is None else f"{s['min']:.6f}"
            record[f"{m}_max_m"] = "" if s is None else f"{s['max']:.6f}"
            record[f"{m}_n"] = 0 if s is None else s["n"]
        records.append(record)
    return pd.DataFrame.from_records(records)


def _notes(record: dict, rows: list[dict]) -> list[str]:
    """The csv's and tex's notes: the data source, the column groups and the deviations, one line each."""
    lines = [f"data source: {rows[0]['data_source']} ({source_text(rows[0]['data_source'])})"]
    lines += [f"group {g}: {', '.join(m for m, _ in cols)}" for g, cols in column_groups(rows)]
    lines += [f"{m}: {t}" for m, t, _ in rows[0]["columns"]]
    lines += [f"deviation of the learned columns from the paper: {d}" for d in record.get("deviations") or []]
    return lines


def render_csv(rows: list[dict], record: dict | None = None) -> str:
    """The table as csv; with ``record``, preceded by ``#`` comment lines (data source, column groups, what each
    column is, the deviations): read it with ``pandas.read_csv(path, comment="#")`` or skip lines starting "#"."""
    # Object columns keep each value as built (None -> empty, floats as Python writes them).
    table = table_frame(rows).astype(object).to_csv(index=False, lineterminator="\n")
    if record is None:
        return table
    return "".join(f"# {line}\n" for line in _notes(record, rows)) + table


def write_table2(metrics_path: Path, out_dir: Path) -> list[Path]:
    """Write table2.md, table2.csv and table2.tex next to metrics.json; returns their paths."""
    record = read_metrics(metrics_path)
    rows = build_rows(record)
    if not rows:
        raise PaperReproError(f"{metrics_path}: no entries to tabulate")
    return [
        atomic_write_text(out_dir / "table2.md", render_markdown(record, rows, str(metrics_path))),
        atomic_write_text(out_dir / "table2.csv", render_csv(rows, record)),
        atomic_write_text(out_dir / "table2.tex", render_tex(record, rows)),
    ]
