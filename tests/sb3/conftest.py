"""Apply ``exclusions.py`` to the vendored SB3 tests: skip what sbx_fast cannot run (with the reason), mark the tests
that need torch ``bench`` (they run with ``-m bench`` where torch is installed) and the slow ones ``expensive``
(they run with ``-m expensive``)."""

from __future__ import annotations

import fnmatch

import pytest

from .exclusions import EXCLUDED, EXCLUDED_FILES, NEEDS_TORCH, SLOW

collect_ignore = list(EXCLUDED_FILES)


def _match(nodeid: str, patterns: dict[str, list[str]]) -> str | None:
    name = nodeid.split("tests/sb3/", 1)[-1]
    for reason, globs in patterns.items():
        for glob in globs:
            if fnmatch.fnmatchcase(name, glob) or fnmatch.fnmatchcase(name, glob + "[[]*"):
                return reason
    return None


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    for item in items:
        if "tests/sb3/" not in item.nodeid:
            continue
        reason = _match(item.nodeid, EXCLUDED)
        if reason is not None:
            item.add_marker(pytest.mark.skip(reason=f"excluded: {reason}"))
        elif _match(item.nodeid, NEEDS_TORCH) is not None:
            item.add_marker(pytest.mark.bench)
        elif _match(item.nodeid, SLOW) is not None:
            item.add_marker(pytest.mark.expensive)
