"""paper_repro.report.probe: the header and JSON file the validation probes in tools/ share."""

from __future__ import annotations

import json

from paper_repro.config import load_experiment
from paper_repro.report.probe import MACHINE_KEYS, probe_report, write_report

from .conftest import REPO


def test_a_probe_report_names_its_data_and_machine_and_is_written_whole(tmp_path):
    experiment = REPO / "experiments" / "smoke.toml"
    cfg = load_experiment(experiment)
    machine = {"cpu": "AMD EPYC", "cores": 2, "cpu_features": ["avx2"], "memory_gib": 23.5}
    report = probe_report(experiment, cfg, machine, flow={"preset": "medium"})
    assert report["experiment"] == str(experiment) and report["data_source"] == cfg.data.source == "synthetic"
    assert report["flow"] == {"preset": "medium"} and report["machine"] == {k: machine[k] for k in MACHINE_KEYS}
    assert report["sequences"] == {}
    path = write_report(tmp_path / "new" / "dir", "probe.json", report)
    assert path == tmp_path / "new" / "dir" / "probe.json" and json.loads(path.read_text()) == report
    assert [p.name for p in path.parent.iterdir()] == ["probe.json"]  # no temporary file left beside it


def test_a_timing_of_one_sequence_has_no_empty_sequences_table():
    experiment = REPO / "experiments" / "smoke.toml"
    machine = {"cpu": "AMD EPYC", "cores": 2, "cpu_features": ["avx2"]}
    report = probe_report(experiment, load_experiment(experiment), machine, per_sequence=False, sequence="val")
    assert "sequences" not in report and report["sequence"] == "val" and report["machine"] == machine
