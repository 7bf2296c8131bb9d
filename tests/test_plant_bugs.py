"""tools/plant_bugs.py stays runnable: every planted bug's text is still in its file, exactly once.

The planting itself (running the fast tests once per bug, 10-20 minutes) is `python tools/plant_bugs.py`; this
only catches a refactoring that moves the text a bug replaces, which would otherwise surface there as an error.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def _bugs() -> list[tuple]:
    spec = importlib.util.spec_from_file_location("plant_bugs", REPO / "tools" / "plant_bugs.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.BUGS


@pytest.mark.parametrize("bug", _bugs(), ids=lambda bug: bug[0])
def test_planted_text_occurs_once(bug):
    bid, what, rel, old, planted, tests = bug
    text = (REPO / rel).read_text()
    assert text.count(old) == 1, f"bug {bid} ({what}): its text occurs {text.count(old)} times in {rel}"
    assert planted != old
    files = [t.split("::")[0] for t in tests]  # a test file, or one test in it
    assert files and all((REPO / f).is_file() for f in files), f"bug {bid}: a listed test file is missing"
