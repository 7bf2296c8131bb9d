"""Table II as a LaTeX tabular (``table2.tex``; :mod:`paper_repro.report.table2`)."""

from __future__ import annotations

from paper_repro.methods import BASELINE_DESCRIPTIONS, BASELINE_TITLES, GROUP_QUOTED
from paper_repro.report.table2_rows import (
    QUOTED_COLUMNS,
    cell_text,
    column_groups,
    columns_of,
    footnotes,
    source_text,
    value_text,
)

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
    groups = column_groups(rows)  # measured by the kit, on the data source the notes name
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
        cells = [_tex_escape(r["label"])] + [value_text(r[f"quoted:{c}"]).replace("–", "--") for c in QUOTED_COLUMNS]
        cells += [_tex_escape(cell_text(r[m])) for m, _ in columns]
        lines.append(" & ".join(cells) + r" \\")
    lines += [r"\bottomrule", r"\end{tabular}"]
    deviations = record.get("deviations") or []
    lines += [
        r"\par\smallskip",
        r"{\footnotesize",
        rf"Data: {_tex_escape(source_text(source))}; quoted columns: the paper's numbers; the rest measured by the "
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
    lines += [f"% {_tex_escape(n)}" for n in footnotes(rows)]
    return "\n".join(lines) + "\n"
