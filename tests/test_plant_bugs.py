"""tools/plant_bugs.py (``make plant-bugs``): the table's shape. Whether each plant's text still occurs once, and is
caught, is the plant run's own check (it is minutes), not this one's."""

from __future__ import annotations

import pytest

from .conftest import REPO, load_tool


def test_each_plant_has_a_unique_id_an_existing_file_and_existing_test_files():
    bugs = load_tool("plant_bugs").BUGS
    ids = [b[0] for b in bugs]
    assert len(ids) == len(set(ids))
    for bid, what, rel, old, new, tests in bugs:
        assert (REPO / rel).is_file(), f"plant {bid}: {rel}"
        assert old != new and what, f"plant {bid}"
        assert tests, f"plant {bid} names no test"
        for test in tests:
            assert (REPO / test.split("::")[0]).is_file(), f"plant {bid}: {test}"


def test_an_unknown_plant_is_refused_before_the_tree_is_copied(monkeypatch):
    tool = load_tool("plant_bugs")
    monkeypatch.setattr(tool, "copy_of_the_working_tree", lambda: pytest.fail("copied"))
    with pytest.raises(SystemExit) as e:
        tool.main(["no-such-plant"])
    assert e.value.code == 2
