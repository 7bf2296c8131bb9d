"""The command line turns bad input into one line on stderr and exit status 2, never a traceback."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from paper_repro.cli import main

GOOD = "1.0 0 0 0 0 0 0 1\n2.0 1 0 0 0 0 0 1\n3.0 1 1 0 0 0 0 1\n4.0 0 1 1 0 0 0 1\n"


@pytest.mark.parametrize(
    ("bad", "expected"),
    [
        ("1.0 0 0 0 0 0 1\n", "est.txt:1: found 7 entries, expected 8 per row"),
        ("1.0 0 0 x 0 0 0 1\n", "est.txt:1: column 4 is 'x', expected a number"),
        ("2.0 0 0 0 0 0 0 1\n1.0 0 0 0 0 0 0 1\n", "est.txt:2: timestamp 1.000000 is earlier than"),
        ("1.0 0 0 0 0 0 0 1\n1.0 0 0 0 0 0 0 1\n", "est.txt:2: duplicated timestamp"),
        ("1.0 0 0 0 0 0 0 3\n", "est.txt:1: quaternion (qx qy qz qw) has norm 3.0000, expected unit length"),
        ("", "est.txt: holds no data rows"),
    ],
)
def test_bad_trajectory_gives_one_line_and_exit_2(tmp_path, capsys, bad, expected):
    (tmp_path / "gt.txt").write_text(GOOD)
    (tmp_path / "est.txt").write_text(bad)
    code = main(["evaluate", str(tmp_path / "gt.txt"), str(tmp_path / "est.txt")])
    captured = capsys.readouterr()
    assert code == 2
    assert captured.out == ""
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1
    assert lines[0].startswith("paper-repro evaluate: error: ")
    assert expected in lines[0]


def test_missing_file_through_a_real_process(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "paper_repro", "evaluate", str(tmp_path / "gt.txt"), str(tmp_path / "e.txt")],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert proc.stderr.strip() == f"paper-repro evaluate: error: {tmp_path / 'gt.txt'}: file not found"


def test_no_json_written_on_error(tmp_path):
    (tmp_path / "gt.txt").write_text(GOOD)
    (tmp_path / "est.txt").write_text("1.0 0 0 0 0 0 1\n")
    assert (
        main(["evaluate", str(tmp_path / "gt.txt"), str(tmp_path / "est.txt"), "--json", str(tmp_path / "m.json")]) == 2
    )
    assert not (tmp_path / "m.json").exists()


def test_a_tensorflow_command_error_is_the_only_line_on_stderr(tmp_path):
    """TensorFlow's oneDNN / absl / CPU-feature notes are held back: the kit's one line is all of stderr."""
    (tmp_path / "seq").mkdir()
    env = {k: v for k, v in os.environ.items() if k != "TF_CPP_MIN_LOG_LEVEL"}
    model = tmp_path / "net.keras"
    model.write_bytes(b"")  # found, but no config beside it (a missing model is named as such: test_user_files.py)
    argv = ["odometry", "--model", str(model), "--sequence", str(tmp_path / "seq"), "--out", str(tmp_path / "e.txt")]
    proc = subprocess.run(
        [sys.executable, "-m", "paper_repro", *argv], capture_output=True, text=True, check=False, env=env
    )
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        f"paper-repro odometry: error: {tmp_path / 'config.toml'}: no experiment config beside the model; "
        "pass --experiment with the config it was trained with"
    ]


def test_held_stderr_echoes_what_it_caught_when_the_block_fails(capfd):
    from paper_repro.native_stderr import held_stderr

    with held_stderr():
        os.write(2, b"hidden note\n")
    assert capfd.readouterr().err == ""
    with pytest.raises(RuntimeError), held_stderr():
        os.write(2, b"the reason\n")
        raise RuntimeError("import failed")
    assert capfd.readouterr().err == "the reason\n"


@pytest.mark.parametrize(("flags", "shown"), [([], True), (["--quiet"], False), (["--verbose"], True)])
def test_progress_goes_to_stderr_unless_quiet(capsys, flags, shown):
    import logging

    from paper_repro.cli import build_parser
    from paper_repro.log import configure_logging

    args = build_parser().parse_args([*flags, "config", "--experiment", "experiments/smoke.toml"])
    configure_logging(logging.WARNING if args.quiet else logging.DEBUG if args.verbose else logging.INFO)
    logging.getLogger("paper_repro.train").info("training imu on fr1_desk")
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err == ("training imu on fr1_desk\n" if shown else "")
    configure_logging()


def test_prepare_refuses_synthetic_data_read_where_it_is_not_rendered(tmp_path, capsys):
    from .conftest import REPO

    experiment = REPO / "experiments" / "demo.toml"
    code = main(["prepare", "--experiment", str(experiment), "--set", f"data.root={tmp_path / 'elsewhere'}"])
    captured = capsys.readouterr()
    assert code == 2 and captured.out == ""
    assert captured.err == (
        f"paper-repro prepare: error: {experiment}: synthetic data must be rendered where it is read "
        "(synth.root = data.root) and every split's sequence must be in synth.sequences; missing: none\n"
    )
    assert not (tmp_path / "elsewhere").exists()  # refused before any work


def test_every_set_flag_is_the_one_helper(monkeypatch):
    """--set is declared once (paper_repro.cli.common.add_set_arg): every command that takes it collects each
    KEY=VALUE, in order, into the same place."""
    import argparse

    from paper_repro.cli import build_parser, common

    declared = []
    real = common.add_set_arg

    def spy(p, *args, **kwargs):
        declared.append(p.prog.split()[-1])
        return real(p, *args, **kwargs)

    monkeypatch.setattr(common, "add_set_arg", spy)
    for module in ("paper_repro.cli.bench", "paper_repro.cli.predict"):
        monkeypatch.setattr(f"{module}.add_set_arg", spy)
    parser = build_parser()
    commands = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction)).choices
    with_set = sorted(name for name, p in commands.items() if any("--set" in a.option_strings for a in p._actions))
    assert with_set == sorted(declared) and {"bench", "odometry", "train", "baseline"} <= set(with_set)
    for name in with_set:
        (action,) = (a for a in commands[name]._actions if "--set" in a.option_strings)
        assert (action.dest, action.default, action.metavar) == ("overrides", [], "KEY=VALUE"), name


def test_each_command_says_where_it_is_built_whether_it_loads_tensorflow(monkeypatch):
    """One registry: a command's parser marks it (``set_defaults(tensorflow=True)``); main imports TensorFlow for
    exactly the marked ones, and the light commands stay unmarked."""
    import argparse

    import paper_repro.cli as cli

    marked = cli.tensorflow_commands()
    assert {"pretrain", "train", "predict", "odometry", "calibrate", "unseen", "bench", "export-weights"} <= marked
    assert not marked & {"config", "evaluate", "table2", "figure5", "check", "download", "synth", "budget"}
    # a command added the same way is picked up with no second list to keep in step
    parser = cli.build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    sub.add_parser("toy").set_defaults(run=lambda args: 0, tensorflow=True)
    assert cli.tensorflow_commands(parser) == marked | {"toy"}
    # and main imports TensorFlow for a marked command only
    imported: list[bool] = []
    monkeypatch.setattr(cli, "import_tensorflow_quietly", lambda: imported.append(True))
    monkeypatch.setattr(cli, "build_parser", lambda: parser)
    assert cli.main(["toy"]) == 0 and imported == [True]
    sub.add_parser("light").set_defaults(run=lambda args: 0)
    assert cli.main(["light"]) == 0 and imported == [True]
