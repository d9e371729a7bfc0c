"""Whole-pipeline benchmark: wall time of `workbench run` (no arguments: the sample scene,
every stage, the report) in a fresh output folder; the target is <= 90 s on the 2-core
development machine. Prints the time of each stage from run.json and one JSON line; exits
with status 1 when over the target.

    python benchmarks/bench_run.py
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

TARGET_S = 90.0


def main() -> None:
    with tempfile.TemporaryDirectory() as folder:
        out = Path(folder) / "run"
        started = time.perf_counter()
        subprocess.run(
            [
                sys.executable,
                "-c",
                "from workbench.framework.cli import main; main()",
                "run",
                "--out",
                out,
            ],
            check=True,
            capture_output=True,
        )
        total_s = time.perf_counter() - started
        stages = json.loads((out / "run.json").read_text())["stages"]
    seconds = {stage: record["seconds"] for stage, record in stages.items()}
    for stage, value in seconds.items():
        print(f"{stage:<16} {value:7.1f} s")
    verdict = "within" if total_s <= TARGET_S else "over"
    print(f"{'workbench run':<16} {total_s:7.1f} s ({verdict} the {TARGET_S:.0f} s target)")
    print(json.dumps({"total_s": total_s, **{f"{k}_s": v for k, v in seconds.items()}}))
    if total_s > TARGET_S:
        raise SystemExit(1)


if __name__ == "__main__":
    main()
