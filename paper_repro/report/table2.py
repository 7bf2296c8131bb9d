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

import tomllib
from pathlib import Path

import numpy as np
import pandas as pd

from paper_repro.atomic import atomic_write_text
from paper_repro.errors import PaperReproError
from paper_repro.methods import (
    BASELINE_DESCRIPTIONS,
    BASELINE_TITLES,
    GROUP_DEVIATION,
    GROUP_LEARNED,
    GROUP_QUOTED,
    GROUPS,
    LEARNED_TITLES,
    methods_record,
)
from paper_repro.paths import calibrated_method
from paper_repro.report.quoted import PAPER_ROWS, QUOTED_ATE_RMSE_M, QUOTED_MISMATCHES, QUOTED_SOURCES
from paper_repro.report.record import read_metrics
from paper_repro.tum.sequences import get_sequence

# (metrics.json method, column title): the networks, then the baselines
LEARNED_COLUMNS = list(LEARNED_TITLES.items())
BASELINE_COLUMNS = list(BASELINE_TITLES.items())
MEASURED_COLUMNS = [*LEARNED_COLUMNS, *BASELINE_COLUMNS]
LEARNED = tuple(m for m, _ in LEARNED_COLUMNS)
QUOTED_COLUMNS = list(QUOTED_ATE_RMSE_M)
# A network's calibrated trajectory (paper_repro.calibration; a deviation), shown only where metrics.json has one.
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


def _groups(rows: list[dict]) -> list[tuple[str, list[tuple[str, str]]]]:
    """(group, its columns) of the measured columns, in order, for groups that have any."""
    out: list[tuple[str, list[tuple[str, str]]]] = []
    for m, t, g in rows[0]["columns"]:
        if not out or out[-1][0] != g:
            out.append((g, []))
        out[-1][1].append((m, t))
    return out


def _header(title: str, group: str) -> str:
    return f"{title} (learned)" if group == GROUP_LEARNED else title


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
    groups = [(GROUP_QUOTED, [(c, c) for c in QUOTED_COLUMNS]), *_groups(rows)]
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


def method_info_of_rows(rows: list[dict]) -> dict[str, list[str]]:
    """method -> the classical parts of its network (metrics.json's ``methods``), as the rows carry them."""
    return rows[0].get("classical_inputs", {})


def _source_text(source: str) -> str:
    return "synthetic sequences (the embedded default), not TUM" if source == "synthetic" else "TUM RGB-D"


def render_markdown(record: dict, rows: list[dict], metrics_path: str) -> str:
    source = rows[0]["data_source"]
    columns = columns_of(rows)
    seeds = max((r[m]["n"] for r in rows for m in LEARNED if r[m]), default=0)
    head = ["Sequence"] + [f"{c} (quoted [q{k + 1}])" for k, c in enumerate(QUOTED_COLUMNS)]
    head += [_header(title, group) for _, title, group in rows[0]["columns"]]
    lines = [
        f"# Table II: ATE RMSE (m), experiment `{record['experiment']}`",
        "",
        f"Data: **{_source_text(source)}**."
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
        cells = [r["label"]] + [_fmt(r[f"quoted:{c}"]) for c in QUOTED_COLUMNS]
        cells += [_cell(r[m]) for m, _ in columns]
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
    lines += [f"- {n}" for n in _footnotes(rows)]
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
    lines = [f"data source: {rows[0]['data_source']} ({_source_text(rows[0]['data_source'])})"]
    lines += [f"group {g}: {', '.join(m for m, _ in cols)}" for g, cols in _groups(rows)]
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


_TEX = {
    "\\": r"\textbackslash{}",
    "&": r"\&",
    "%": r"\%",
    "_": r"\_",
    "#": r"\#",
    "$": r"\$",
    "{": r"\{",
    "}": r"\}",
    "~": r"\textasciitilde{}",
    "^": r"\textasciicircum{}",
    "–": "--",
}


def _tex_escape(text: str) -> str:
    return "".join(_TEX.get(ch, ch) for ch in text)


def render_tex(record: dict, rows: list[dict]) -> str:
    columns = columns_of(rows)
    n_q, n_m = len(QUOTED_COLUMNS), len(columns)
    groups = _groups(rows)  # measured by the kit, on the data source the notes name
    source = rows[0]["data_source"]
    lines = [
        "% Table II built by paper_repro from metrics.json; quoted columns are the paper's numbers.",
        r"\begin{tabular}{l" + "r" * (n_q + n_m) + "}",
        r"\toprule",
        " & "
        + rf"\multicolumn{{{n_q}}}{{c}}{{{_tex_escape(GROUP_QUOTED)}}}"
        + "".join(rf" & \multicolumn{{{len(cols)}}}{{c}}{{{_tex_escape(g)}}}" for g, cols in groups)
        + r" \\",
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
    lines += [r"\bottomrule", r"\end{tabular}"]
    deviations = record.get("deviations") or []
    lines += [
        r"\par\smallskip",
        r"{\footnotesize",
        rf"Data: {_tex_escape(_source_text(source))}; quoted columns: the paper's numbers; the rest measured by the "
        r"kit. Networks: median over seeds [min--max].",
        *[
            rf"\par {_tex_escape(BASELINE_TITLES[m])}: {_tex_escape(BASELINE_DESCRIPTIONS[m])}."
            for m in BASELINE_TITLES
            if m in dict(columns)
        ],
        r"\par Deviations of the learned columns from the paper's method" + (":" if deviations else ": none."),
        *[
            rf"\par -- \texttt{{{_tex_escape(d.split(': ', 1)[0])}}}: {_tex_escape(d.split(': ', 1)[1])}"
            for d in deviations
        ],
        r"\par}",
        "",
    ]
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
        atomic_write_text(out_dir / "table2.csv", render_csv(rows, record)),
        atomic_write_text(out_dir / "table2.tex", render_tex(record, rows)),
    ]
