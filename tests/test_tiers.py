"""The fast tier by measurement (issue 30): scripts/tier_tests.py's rule and tests/tiers.toml."""

from __future__ import annotations

import importlib.util
import tomllib

import pytest
from conftest import REPO

_spec = importlib.util.spec_from_file_location("tier_tests", REPO / "scripts" / "tier_tests.py")
tier_tests = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(tier_tests)


def test_a_slow_call_or_fixture_sends_the_test_and_the_fixtures_users_to_the_slow_tier(tmp_path):
    log = tmp_path / "durations.log"
    log.write_text(
        "============ slowest durations ============\n"
        "3.10s setup    tests/test_a.py::test_one[x]\n"
        "1.90s call     tests/test_a.py::test_two\n"
        "2.50s call     tests/test_b.py::test_three\n"
        "0.20s teardown tests/test_b.py::test_three\n"
    )
    rows = tier_tests.measured(log)
    assert rows[0] == (3.10, "setup", "tests/test_a.py::test_one[x]") and len(rows) == 4
    tests, heavy = tier_tests.tiers(rows, {"tests/test_a.py::test_one[x]": ["flight"]}, 2.0)
    assert tests == ["tests/test_a.py::test_one[x]", "tests/test_b.py::test_three"]
    assert heavy == ["test_a.py::flight"]  # every test of test_a.py using `flight` goes slow
    assert tier_tests.tiers(rows, {}, 5.0) == ([], [])


def test_a_log_without_durations_is_refused_in_one_line(tmp_path):
    log = tmp_path / "empty.log"
    log.write_text("1261 passed in 95.2s\n")
    with pytest.raises(SystemExit, match="no '--durations' lines"):
        tier_tests.measured(log)


def test_the_shipped_tiers_name_existing_files_and_were_measured():
    t = tomllib.loads((REPO / "tests" / "tiers.toml").read_text())
    assert t["threshold_s"] > 0 and t["host"] and t["date"]
    for node in t["slow_tests"]:
        assert (REPO / node.split("::")[0]).is_file(), node
    for name in t["slow_fixtures"]:
        assert (REPO / "tests" / name.split("::")[0]).is_file(), name


def test_files_that_share_structures_run_on_one_worker(request):
    """conftest.SHARED_STRUCTURES names existing files, each group at least two of them; the
    suite schedules by xdist group (pyproject's addopts), and a test carries its file's group."""
    import conftest

    groups: dict[str, list[str]] = {}
    for name, group in conftest.SHARED_STRUCTURES.items():
        assert (REPO / "tests" / name).is_file(), name
        groups.setdefault(group, []).append(name)
    assert groups and all(len(files) >= 2 for files in groups.values()), groups
    addopts = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["pytest"]["ini_options"]["addopts"]
    assert "--dist loadgroup" in addopts
    marks = [m.args[0] for m in request.node.iter_markers("xdist_group")]
    assert marks == ["test_tiers.py"]  # a file of no group is a group of its own


def test_pinned_groups_exist_and_a_free_worker_takes_its_own_first():
    """conftest.PINNED_WORKER names existing files or SHARED_STRUCTURES groups (a renamed file
    would silently lose its pin), pins to the two workers only, and files of one shared group
    are pinned by their group, not alone; pinned_order gives a free worker its own next group,
    then an unpinned one, then the other worker's, in the queue's order."""
    import conftest

    groups = set(conftest.SHARED_STRUCTURES.values())
    for group, worker in conftest.PINNED_WORKER.items():
        assert group in groups or (REPO / "tests" / group).is_file(), group
        assert group not in conftest.SHARED_STRUCTURES, group  # pinned through its group
        assert worker in (0, 1), (group, worker)
    assert set(conftest.PINNED_WORKER.values()) == {0, 1}
    pins = {"a": 0, "b": 1, "c": 0}
    queue = ["b", "x", "a", "y", "c"]
    assert conftest.pinned_order(queue, 0, pins) == "a"
    assert conftest.pinned_order(queue, 1, pins) == "b"
    assert conftest.pinned_order(["b", "x"], 0, pins) == "x"  # unpinned before the other's
    assert conftest.pinned_order(["b"], 0, pins) == "b"  # the other's when nothing else is left
    assert conftest.pinned_order([], 0, pins) is None
    assert conftest.pinned_order(["b", "x"], 2, pins) == "x"  # a replacement worker (gw2) has no pins
    assert [conftest.worker_index(g) for g in ("gw0", "gw1", "gw2", "main", "gwx")] == [0, 1, 2, -1, -1]


def test_the_pinning_scheduler_reorders_xdists_queue(monkeypatch):
    """The suite's scheduler (conftest.pytest_xdist_make_scheduler) builds on xdist internals:
    LoadGroupScheduling's _assign_work_unit taking the head of an OrderedDict workqueue. With
    two fake workers and three groups, each worker's first unit is its pinned group, and the
    scheduler is used only for two workers (an upgrade of xdist that renames these fails here,
    not silently)."""
    from collections import OrderedDict
    from types import SimpleNamespace

    import conftest
    from xdist.scheduler import LoadGroupScheduling

    assert hasattr(LoadGroupScheduling, "_assign_work_unit")
    opt = SimpleNamespace(dist="loadgroup", tx=["popen"] * 2, loadscopereorder=True, maxschedchunk=None)
    config = SimpleNamespace(option=opt, getvalue=lambda name: getattr(opt, name))
    sched = conftest.pytest_xdist_make_scheduler(config, None)
    assert isinstance(sched, LoadGroupScheduling) and isinstance(sched.workqueue, OrderedDict)
    one = SimpleNamespace(option=SimpleNamespace(dist="loadgroup", tx=["popen"]), getvalue=lambda n: "loadgroup")
    assert conftest.pytest_xdist_make_scheduler(one, None) is None
    a, b = "test_bench.py", "test_cli.py"
    assert conftest.PINNED_WORKER[a] == 0 and conftest.PINNED_WORKER[b] == 1
    taken = []
    sched.workqueue.update({"free.py": {"x": False}, b: {"y": False}, a: {"z": False}})
    # xdist's own assignment sends the queue's head to the node: recorded here instead
    monkeypatch.setattr(
        LoadGroupScheduling, "_assign_work_unit", lambda self, node: taken.append(self.workqueue.popitem(last=False)[0])
    )
    for gid in ("gw0", "gw1", "gw0"):
        sched._assign_work_unit(SimpleNamespace(gateway=SimpleNamespace(id=gid)))
    assert taken == [a, b, "free.py"]
