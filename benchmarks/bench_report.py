"""Report benchmark: wall time of `workbench report RUN` against `marimo export html` of an
empty notebook, measured in the same run (the same machine, the same load). The target is a
ratio of at most 2: the report costs little beyond marimo's own export. Prints both times,
the ratio, and one JSON line.

    python benchmarks/bench_report.py [--run RUN_DIR] [--repeat N]

Without --run, a run of sample_data/push_pick_push is made first (every stage; not timed).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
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


def _run(command: list[str], environment: dict[str, str] | None = None) -> None:
    subprocess.run(command, check=True, capture_output=True, env=environment)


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
        empty_s = best_time(lambda: export_empty(folder), arguments.repeat)
        report_s = best_time(lambda: _run([*WORKBENCH, "report", str(run)]), arguments.repeat)
    ratio = report_s / empty_s
    verdict = "within" if ratio <= TARGET_RATIO else "over"
    print(f"{'empty notebook export':<22} {empty_s:7.1f} s")
    print(f"{'workbench report':<22} {report_s:7.1f} s")
    print(f"{'ratio':<22} {ratio:7.2f}   ({verdict} the target of {TARGET_RATIO:g})")
    print(json.dumps({"empty_export_s": empty_s, "report_s": report_s, "ratio": ratio}))


if __name__ == "__main__":
    main()
