"""Table II (ATE RMSE per test sequence) from ``metrics.json`` only -> ``table2.{md,csv,tex}``.

Columns: the paper's numbers, quoted and marked so, then the kit's measurements: the fused network
(RGB-D + IMU; median over seeds with the min-max), the ablations the paper's conclusion claims (RGB only,
depth only, IMU only, RGB-D), the OpenCV RGB-D odometry baseline and zero motion. Rows are the
experiment's test sequences; synthetic rows say so in their names, and a table holds one data source.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from paper_repro.atomic import atomic_write_text
from paper_repro.errors import PaperReproError
from paper_repro.paths import calibrated_method
from paper_repro.report.quoted import PAPER_ROWS, QUOTED_ATE_RMSE_M, QUOTED_MISMATCHES, QUOTED_SOURCES
from paper_repro.report.record import read_metrics
from paper_repro.tum.sequences import get_sequence

# (metrics.json method, column title): the learned networks, then the baselines
LEARNED_COLUMNS = [
    ("fused", "RGB-D + IMU (fused)"),
    ("rgb", "RGB only"),
    ("depth", "Depth only"),
    ("imu", "IMU only"),
    ("rgbd", "RGB-D"),
]
BASELINE_COLUMNS = [("opencv", "OpenCV RGB-D odometry"), ("zero", "Zero motion")]
MEASURED_COLUMNS = [*LEARNED_COLUMNS, *BASELINE_COLUMNS]
LEARNED = tuple(m for m, _ in LEARNED_COLUMNS)
QUOTED_COLUMNS = list(QUOTED_ATE_RMSE_M)
# A network's calibrated trajectory (paper_repro.calibration; a deviation), shown after the learned columns only
# where metrics.json has one.
CALIBRATED_COLUMNS = [(calibrated_method(m), f"{t}, gains fitted on validation") for m, t in LEARNED_COLUMNS]


def columns_of(rows: list[dict]) -> list[tuple[str, str]]:
    """The measured columns a table shows: every one of MEASURED_COLUMNS, and the calibrated ones it has."""
    calibrated = [(m, t) for m, t in CALIBRATED_COLUMNS if any(r.get(m) for r in rows)]
    return [*LEARNED_COLUMNS, *calibrated, *BASELINE_COLUMNS]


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
        }
        for col in QUOTED_COLUMNS:
            row[f"quoted:{col}"] = QUOTED_ATE_RMSE_M[col].get(paper_row) if paper_row else None
        for method, _ in [*MEASURED_COLUMNS, *CALIBRATED_COLUMNS]:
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


def _fmt(value: float | None) -> str:
    return "–" if value is None else f"{value:.3f}"


def _cell(summary: dict | None) -> str:
    if summary is None:
        return "–"
    if summary["n"] == 1:
        return f"{summary['median']:.3f}"
    return f"{summary['median']:.3f} [{summary['min']:.3f}–{summary['max']:.3f}]"


def _footnotes(rows: list[dict]) -> list[str]:
    notes = [f"[q{k + 1}] {col}: {QUOTED_SOURCES[col]}" for k, col in enumerate(QUOTED_COLUMNS)]
    for col, sequence, text in QUOTED_MISMATCHES:
        notes.append(f"[{col}, {PAPER_ROWS.get(sequence, sequence)}] {text}")
    return notes


def _deviation_lines(record: dict) -> list[str]:
    """The paper's method choices the experiment departs from (metrics.json's ``deviations``), if any."""
    deviations = record.get("deviations") or []  # absent from records written before the key existed
    if not deviations:
        return []
    head = "Deviations from the paper's method in every learned column (REPRODUCE.md section 7):"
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


def render_markdown(record: dict, rows: list[dict], metrics_path: str) -> str:
    source = rows[0]["data_source"]
    columns = columns_of(rows)
    seeds = max((r[m]["n"] for r in rows for m in LEARNED if r[m]), default=0)
    head = ["Sequence"] + [f"{c} (quoted [q{k + 1}])" for k, c in enumerate(QUOTED_COLUMNS)]
    head += [f"{title} (measured)" for _, title in columns]
    lines = [
        f"# Table II: ATE RMSE (m), experiment `{record['experiment']}`",
        "",
        f"Data: **{'synthetic sequences (the embedded default), not TUM' if source == 'synthetic' else 'TUM RGB-D'}**."
        + (
            " The quoted columns are the paper's numbers on the real TUM sequences; a synthetic row shows them"
            " only where it follows that sequence's real trajectory (same motion, rendered rooms), for scale, not as"
            " a like-for-like comparison."
            if source == "synthetic"
            else ""
        ),
        f"Measured columns: computed by this kit from the trajectory files listed in `{metrics_path}` "
        f"(TUM protocol: association within {record['max_diff_s']} s, rigid alignment without scale). "
        + (
            f"Learned methods: median over {seeds} seed(s) [min–max]."
            if seeds > 1
            else "Learned methods: one seed each."
        ),
        *_deviation_lines(record),
        *_calibration_lines(columns),
        "",
        "| " + " | ".join(head) + " |",
        "|" + "|".join(["---"] + ["---:"] * (len(head) - 1)) + "|",
    ]
    for r in rows:
        cells = [r["label"]] + [_fmt(r[f"quoted:{c}"]) for c in QUOTED_COLUMNS]
        cells += [_cell(r[m]) for m, _ in columns]
        lines.append("| " + " | ".join(cells) + " |")
    ranking = ranking_notes(rows)
    if ranking:
        lines += [
            "",
            "Which learned network is best (lowest median ATE), and whether its seeds' range overlaps the others':",
            "",
        ]
        lines += [f"- {n}" for n in ranking]
    lines += ["", "Notes:", ""]
    lines += [f"- {n}" for n in _footnotes(rows)]
    return "\n".join(lines) + "\n"


def ranking_notes(rows: list[dict]) -> list[str]:
    """Per row: the learned method of lowest median ATE, and which others it is separated from.

    "Separated" means the seeds' [min, max] ranges do not overlap; only then does the table support a claim
    that one network beats another on that sequence. Rows with a single seed per method say so.
    """
    titles = dict([*MEASURED_COLUMNS, *CALIBRATED_COLUMNS])
    notes = []
    for r in rows:
        have = [(m, r[m]) for m in [*LEARNED, *dict(CALIBRATED_COLUMNS)] if r.get(m)]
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


def render_csv(rows: list[dict]) -> str:
    # Object columns keep each value as built (None -> empty, floats as Python writes them).
    return table_frame(rows).astype(object).to_csv(index=False, lineterminator="\n")


def _tex_escape(text: str) -> str:
    for a, b in (("\\", r"\textbackslash{}"), ("&", r"\&"), ("%", r"\%"), ("_", r"\_"), ("#", r"\#"), ("–", "--")):
        text = text.replace(a, b)
    return text


def render_tex(record: dict, rows: list[dict]) -> str:
    columns = columns_of(rows)
    n_q, n_m = len(QUOTED_COLUMNS), len(columns)
    lines = [
        "% Table II built by paper_repro from metrics.json; quoted columns are the paper's numbers.",
        r"\begin{tabular}{l" + "r" * (n_q + n_m) + "}",
        r"\toprule",
        rf" & \multicolumn{{{n_q}}}{{c}}{{Quoted from the paper}} & \multicolumn{{{n_m}}}{{c}}{{Measured by the kit "
        rf"({_tex_escape(rows[0]['data_source'])} data)}} \\",
        "Sequence & "
        + " & ".join(_tex_escape(c) + f"$^{{q{k + 1}}}$" for k, c in enumerate(QUOTED_COLUMNS))
        + " & "
        + " & ".join(_tex_escape(t) for _, t in columns)
        + r" \\",
        r"\midrule",
    ]
    for r in rows:
        cells = [_tex_escape(r["label"])] + [_fmt(r[f"quoted:{c}"]).replace("–", "--") for c in QUOTED_COLUMNS]
        cells += [_tex_escape(_cell(r[m])) for m, _ in columns]
        lines.append(" & ".join(cells) + r" \\")
    lines += [r"\bottomrule", r"\end{tabular}", ""]
    lines += [f"% {_tex_escape(n)}" for n in _footnotes(rows)]
    return "\n".join(lines) + "\n"


def write_table2(metrics_path: Path, out_dir: Path) -> list[Path]:
    """Write table2.md, table2.csv and table2.tex next to metrics.json; returns their paths."""
    record = read_metrics(metrics_path)
    rows = build_rows(record)
    if not rows:
        raise PaperReproError(f"{metrics_path}: no entries to tabulate")
    return [
        atomic_write_text(out_dir / "table2.md", render_markdown(record, rows, str(metrics_path))),
        atomic_write_text(out_dir / "table2.csv", render_csv(rows)),
        atomic_write_text(out_dir / "table2.tex", render_tex(record, rows)),
    ]
