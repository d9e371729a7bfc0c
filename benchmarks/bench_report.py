"""Report benchmark: wall time of `workbench report RUN` against `marimo export html` of an
empty notebook, measured in the same run (the same machine, the same load). The target is a
ratio of at most 2: the report costs little beyond marimo's own export. Prints both times,
the ratio, and one JSON line; the CPU time of each is printed too, the steadier measure on a busy
machine.

    python benchmarks/bench_report.py [--run RUN_DIR] [--repeat N]

Without --run, a run of sample_data/push_pick_push is made first (every stage; not timed).
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path

from timing import best_time

from workbench.report.export import export_environment

TARGET_RATIO = 2.0
REPO = Path(__file__).resolve().parent.parent
SCENE = REPO / "sample_data" / "push_pick_push"
EMPTY_NOTEBOOK = """import marimo

app = marimo.App()


@app.cell
def _():
    return


if __name__ == "__main__":
    app.run()
"""
WORKBENCH = [sys.executable, "-c", "from workbench.framework.cli import main; main()"]


def _children_cpu_s() -> float:
    """CPU seconds (user and system) of every finished child process so far."""
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def _run(command: list[str], environment: dict[str, str] | None = None) -> None:
    subprocess.run(command, check=True, capture_output=True, env=environment)


def _timed(work: Callable[[], None], repeat: int) -> tuple[float, float]:
    """The fastest wall time of `repeat` runs of `work`, and their mean CPU time (s)."""
    before = _children_cpu_s()
    wall_s = best_time(work, repeat)
    return wall_s, (_children_cpu_s() - before) / repeat


def export_empty(folder: Path) -> None:
    """`marimo export html` of an empty notebook, as `workbench report` calls it (the same
    options and environment)."""
    notebook = folder / "empty.py"
    notebook.write_text(EMPTY_NOTEBOOK, encoding="utf-8")
    command = [sys.executable, "-m", "marimo", "export", "html", "--no-include-code", "-f"]
    _run([*command, str(notebook), "-o", str(folder / "empty.html")], export_environment())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--run", type=Path, help="a run folder (default: one made of the sample)")
    parser.add_argument("--repeat", type=int, default=3, help="runs of each; the fastest counts")
    arguments = parser.parse_args()
    with tempfile.TemporaryDirectory() as scratch:
        folder = Path(scratch)
        run = arguments.run
        if run is None:
            run = folder / "run"
            _run([*WORKBENCH, "run", str(SCENE), "--out", str(run)])
        empty_s, empty_cpu_s = _timed(lambda: export_empty(folder), arguments.repeat)
        report = [*WORKBENCH, "report", str(run)]
        report_s, report_cpu_s = _timed(lambda: _run(report), arguments.repeat)
    ratio = report_s / empty_s
    verdict = "within" if ratio <= TARGET_RATIO else "over"
    print(f"{'':<22} {'wall':>7}   {'CPU':>7}")
    print(f"{'empty notebook export':<22} {empty_s:7.1f} s {empty_cpu_s:7.1f} s")
    print(f"{'workbench report':<22} {report_s:7.1f} s {report_cpu_s:7.1f} s")
    cpu_ratio = report_cpu_s / empty_cpu_s
    target = f"(wall: {verdict} the target of {TARGET_RATIO:g})"
    print(f"{'ratio':<22} {ratio:7.2f}   {cpu_ratio:7.2f}   {target}")
    figures = {"empty_export_s": empty_s, "report_s": report_s, "ratio": ratio}
    figures |= {"empty_export_cpu_s": empty_cpu_s, "report_cpu_s": report_cpu_s}
    print(json.dumps(figures | {"cpu_ratio": cpu_ratio}))


if __name__ == "__main__":
    main()
