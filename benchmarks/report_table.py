"""How the benchmarks here report: lines for the reader, then the figures as one JSON line (the
figures the docs quote)."""

from __future__ import annotations

import json
from collections.abc import Mapping


def report(benchmark: str, figures: Mapping[str, float], *lines: str) -> None:
    """Print each of `lines`, then `{"benchmark": benchmark, **figures}` as one JSON line."""
    for line in lines:
        print(line)
    print(json.dumps({"benchmark": benchmark, **figures}))
