"""The run report for offline viewing: notebooks/report.py exported to RUN/report/index.html.

`marimo export html` writes a page that loads marimo's frontend (JavaScript, CSS, fonts)
from a public CDN. The installed marimo package ships the same frontend files: they are
copied beside the page (hard-linked where the file system allows) and the page's CDN
addresses rewritten to relative ones, so the report renders without network access. The
frontend is made of ES modules, which browsers refuse on file:// pages: serve the folder,
e.g. `python -m http.server --directory RUN/report`. The page says so in static HTML inside
marimo's mount point, which the frontend replaces when it starts: opened with a double
click, the page shows how to view it instead of a blank page.

marimo runs as a subprocess: the package never imports it. On Linux the subprocess is told
to die with its parent (`prctl(PR_SET_PDEATHSIG, SIGKILL)`), so killing `workbench report` or
`workbench run`, even with SIGKILL, stops the export too; on other systems an orphaned export
ends by itself, within EXPORT_TIMEOUT_S at most. A report killed midway leaves its temporary
folder, `RUN/.report-<pid>-*`; the next report of the run removes every such folder whose
process is gone.
"""

from __future__ import annotations

import ctypes
import importlib.util
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
from collections.abc import Callable
from html import escape as html_escape
from pathlib import Path

from workbench.errors import DataFileError, WorkbenchError
from workbench.framework.runfolder import RunFolder
from workbench.io import read_json

REPORT_FOLDER = "report"
CDN_ASSETS = re.compile(r"https://cdn\.jsdelivr\.net/npm/@marimo-team/frontend@[^/\"'\s]+/dist/")
FRONTEND_SKIPPED = ("index.html", "*.md")  # marimo's own page and notes, not needed beside ours
EXPORT_TIMEOUT_S = 600
MOUNT_POINT = '<div id="root"></div>'
VIEWING_NOTE = """<div id="root">
<div style="font: 16px/1.5 sans-serif; max-width: 44em; margin: 3em auto">
<h1 style="font-size: 1.4em">Workbench run report</h1>
<p>This page loads its figures with JavaScript modules, which browsers do not run on a page
opened as a file. Serve this folder and open it over http:</p>
<pre style="background: #f4f4f4; padding: 0.8em">python -m http.server --directory {folder}</pre>
<p>then open <a href="http://localhost:8000/">http://localhost:8000/</a>.</p>
</div></div>"""


def notebooks_dir() -> Path:
    """The notebooks: shipped inside the installed package, or the source tree's notebooks/."""
    package = Path(__file__).resolve().parent.parent
    for folder in (package / "notebooks", package.parent / "notebooks"):
        if (folder / "report.py").is_file():
            return folder
    raise WorkbenchError(f"report.py not found in {package / 'notebooks'} or the source tree")


def marimo_frontend() -> Path:
    """The folder of marimo's frontend files in the installed marimo package."""
    spec = importlib.util.find_spec("marimo")
    if spec is None or spec.origin is None:
        raise WorkbenchError("marimo is not installed; `pip install marimo`")
    static = Path(spec.origin).parent / "_static"
    if not (static / "assets").is_dir():
        raise WorkbenchError(f"{static}: marimo's frontend files not found")
    return static


def bytecode_dir() -> Path:
    """Where the export keeps bytecode and marimo's session snapshot (PYTHONPYCACHEPREFIX):
    the user's cache folder, kept between reports so that modules are compiled once."""
    cache = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(cache) / "workbench" / "pycache"


def export_environment() -> dict[str, str]:
    """The environment `marimo export` runs in: bytecode and marimo's session snapshot in
    `bytecode_dir()`, bytecode written there even where PYTHONDONTWRITEBYTECODE is set (with
    a prefix and no bytecode written, every module imported, marimo, matplotlib, scipy, is
    compiled anew each time: about an empty export's time again)."""
    environment = {**os.environ, "PYTHONPYCACHEPREFIX": str(bytecode_dir())}
    environment.pop("PYTHONDONTWRITEBYTECODE", None)
    return environment


PR_SET_PDEATHSIG = 1  # linux/prctl.h


def die_with_parent() -> Callable[[], None] | None:
    """A `preexec_fn` that makes the child get SIGKILL when this process ends (Linux), or
    None where the system has no such request."""
    if not sys.platform.startswith("linux"):
        return None
    prctl = ctypes.CDLL(None, use_errno=True).prctl  # looked up before the fork
    parent = os.getpid()

    def request() -> None:
        prctl(PR_SET_PDEATHSIG, signal.SIGKILL)
        if os.getppid() != parent:  # the parent ended before the request: end now
            os._exit(1)

    return request


def export_html(run_dir: Path, html: Path, compare: Path | None = None) -> None:
    """Run report.py on `run_dir` with `marimo export html` (no code shown), writing `html`;
    with `compare`, the report compares the two runs.

    marimo's session snapshot and bytecode go to `bytecode_dir()` (`export_environment`), not
    beside the notebook, which may be read-only in an installed package.
    """
    notebook = notebooks_dir() / "report.py"
    arguments = ["--run", str(run_dir.resolve())]
    if compare is not None:
        arguments += ["--compare", str(compare.resolve())]
    command = [sys.executable, "-m", "marimo", "export", "html", "--no-include-code", "-f"]
    try:
        result = subprocess.run(
            [*command, str(notebook), "-o", str(html), "--", *arguments],
            env=export_environment(),
            capture_output=True,
            text=True,
            timeout=EXPORT_TIMEOUT_S,
            preexec_fn=die_with_parent(),
        )
    except subprocess.TimeoutExpired:
        raise WorkbenchError(
            f"exporting {notebook} for {run_dir} took more than {EXPORT_TIMEOUT_S} s; stopped"
        ) from None
    if result.returncode != 0 or not html.is_file():
        output = (result.stdout + result.stderr).strip()
        raise WorkbenchError(f"exporting {notebook} for {run_dir} failed:\n{output[-3000:]}")


def _link_or_copy(source: str, target: str) -> None:
    try:
        os.link(source, target)
    except OSError:
        shutil.copy2(source, target)


def make_offline(html: Path, folder: Path) -> None:
    """Copy marimo's frontend beside `html`, point the page's asset addresses at it, and put
    the note on how to view it (serve `folder`) where the frontend mounts."""
    shutil.copytree(
        marimo_frontend(),
        html.parent,
        ignore=shutil.ignore_patterns(*FRONTEND_SKIPPED),
        copy_function=_link_or_copy,
        dirs_exist_ok=True,
    )
    page = html.read_text(encoding="utf-8")
    if page.count(MOUNT_POINT) != 1:
        raise WorkbenchError(f"{html}: marimo's mount point {MOUNT_POINT} not found once")
    page = page.replace(MOUNT_POINT, VIEWING_NOTE.format(folder=html_escape(str(folder))))
    html.write_text(CDN_ASSETS.sub("./", page), encoding="utf-8")


def checked_run_folder(path: Path) -> RunFolder:
    """The run folder at `path`; raises WorkbenchError when it is none: no folder, no
    run.json, or a run.json that is not a JSON object with the scene and the stages."""
    run = RunFolder(Path(path))
    if not run.root.is_dir():
        found = "a file" if run.root.exists() else "nothing there"
        raise WorkbenchError(f"{run.root}: expected a run folder, found {found}")
    if not run.record_path.is_file():
        raise WorkbenchError(
            f"{run.root}: not a run folder (no run.json); `workbench run SCENE --out "
            f"{run.root}` makes one"
        )
    record = read_json(run.record_path)
    if not isinstance(record, dict) or not isinstance(record.get("stages"), dict):
        raise DataFileError(
            f'{run.record_path}: expected a JSON object with "scene" and "stages" (the '
            "record `workbench run` writes)"
        )
    for stage, entry in record["stages"].items():
        if not isinstance(entry, dict) or not isinstance(entry.get("name"), str):
            raise DataFileError(
                f"{run.record_path}, field 'stages.{stage}': expected an object with the "
                "implementation's name (and its parameters, seconds and figures)"
            )
    return run


def remove_stale_reports(run: RunFolder) -> list[Path]:
    """Remove the temporary folders (`.report-<pid>-*`) of reports whose process is gone;
    returns them."""
    stale = []
    for folder in run.root.glob(f".{REPORT_FOLDER}-*"):
        pid = folder.name.split("-")[1]
        if folder.is_dir() and not (pid.isdigit() and _running(int(pid))):
            shutil.rmtree(folder, ignore_errors=True)
            stale.append(folder)
    return stale


def _running(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process
        pass
    return True


def warn(message: str) -> None:
    """Print a warning of the report on standard error."""
    print(f"workbench: warning: {message}", file=sys.stderr)


def write_report(
    run_dir: Path, compare: Path | None = None, notify: Callable[[str], None] = warn
) -> Path:
    """Write RUN/report/ (index.html and marimo's frontend) for the run; the page's path.

    The report shows whatever stages the run has files for; with `compare` (another run of
    the scene, another planner say) also a table comparing the two runs' replays. Stage files
    that are missing or cannot be read are marked in the report and listed to `notify`, in
    one line; the report is written all the same. It is built in a temporary folder and
    renamed when complete, replacing an earlier report; temporary folders of killed reports
    are removed first. Raises WorkbenchError when `run_dir` or `compare` is no run folder.
    """
    from workbench.report.runs import load_run  # loads the model and the scene

    run = checked_run_folder(run_dir)
    other = None if compare is None else checked_run_folder(compare).root
    remove_stale_reports(run)
    problems = load_run(run.root).problems
    if problems:
        listing = "; ".join(f"{path} {text}" for path, text in problems.items())
        notify(f"report of {run.root} marks {len(problems)} stage files: {listing}")
    target = run.root / REPORT_FOLDER
    work = Path(tempfile.mkdtemp(prefix=f".{REPORT_FOLDER}-{os.getpid()}-", dir=run.root))
    try:
        export_html(run.root, work / "index.html", other)
        make_offline(work / "index.html", target)
        shutil.rmtree(target, ignore_errors=True)
        os.replace(work, target)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return target / "index.html"
