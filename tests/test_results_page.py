"""docs/results.md names the tests that hold its figures: every one it names exists."""

from __future__ import annotations

import re
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def test_every_test_the_results_page_names_exists() -> None:
    page = (REPO / "docs" / "results.md").read_text(encoding="utf-8")
    sources = {path.name: path.read_text(encoding="utf-8") for path in REPO.glob("tests/*.py")}
    files = set(re.findall(r"(test_\w+\.py)", page))
    assert files and files <= set(sources), files - set(sources)
    for name in set(re.findall(r"`(test_\w+)`", page)):
        assert any(f"def {name}(" in text for text in sources.values()), name
