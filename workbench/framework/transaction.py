"""A run as a transaction: all of it lands in the run folder, or none of it does.

The stages write into a staging folder beside the target, `.<name>.staging-<pid>`. On success
the two folders are exchanged in one atomic rename (Linux's renameat2 RENAME_EXCHANGE; where
the system lacks it, the target is first moved aside to `.<name>.previous`) and the earlier run,
now in the staging folder, is removed. On any failure the target is left exactly as it was and
the attempt is kept beside it as `<name>.failed/` (replacing an older one), with `error.log`
saying what went wrong.

A lock file, `.<name>.lock`, held for the whole run (report included), refuses a second run
into the same folder; the operating system releases it when the holder dies, however it dies.
The next run into the folder, holding the lock, removes the staging folders of killed runs,
and finishes or undoes a two-step commit a kill interrupted: with the target present the
commit had happened and `.previous` is removed, without it `.previous` is put back.
"""

from __future__ import annotations

import ctypes
import errno
import fcntl
import os
import shutil
import tempfile
import traceback
from collections.abc import Callable, Iterator
from contextlib import contextmanager, suppress
from pathlib import Path
from typing import TextIO

from workbench.errors import Terminated, WorkbenchError
from workbench.framework.runfolder import RunFolder

AT_FDCWD, RENAME_EXCHANGE = -100, 2  # from <fcntl.h> and <linux/fs.h>
FAILED_SUFFIX = ".failed"
ERROR_LOG = "error.log"


class RunFolderError(WorkbenchError):
    """The output folder cannot take a run: it is a file, not a run, busy or not writable."""


def sibling(target: Path, role: str) -> Path:
    """A hidden sibling of the target: its lock, a staging folder or the previous run."""
    return target.with_name(f".{target.name}.{role}")


def failed_attempt(target: Path) -> Path:
    """Where a failed attempt to write `target` is kept."""
    return target.with_name(target.name + FAILED_SUFFIX)


def check_parents(target: Path, kind: str) -> None:
    """Refuse a target (a `kind`, e.g. "run folder") that would lie under a file."""
    for parent in reversed(target.parents):
        if parent.exists() and not parent.is_dir():
            raise RunFolderError(f"cannot make the {kind} {target}: {parent} is a file")


def run_folder_path(target: Path) -> Path:
    """The absolute path of a run folder, through a symbolic link to it: its siblings (lock,
    staging) lie beside the folder the run lands in."""
    target = Path(os.path.abspath(target))
    return target.resolve() if target.is_symlink() else target


def check_target(target: Path) -> None:
    """Refuse a target that is a file, lies under a file, is or holds the working folder, or
    is a folder holding something other than a run (a run would replace it)."""
    check_parents(target, "run folder")
    if Path.cwd().is_relative_to(target):
        raise RunFolderError(
            f"{target} holds the working folder, which a run would replace; run from elsewhere"
        )
    if target.exists() and not target.is_dir():
        raise RunFolderError(f"{target} is a file; the run folder must be a new or run folder")
    if target.is_dir() and any(target.iterdir()) and not RunFolder(target).record_path.is_file():
        raise RunFolderError(
            f"{target} holds files but no run.json, so it is not a run folder; a run replaces "
            "its folder whole: choose a new folder, an empty one or an earlier run's"
        )


def writable_parent(target: Path) -> Path:
    """The target's parent folder, made if missing; RunFolderError when it cannot be made or
    written in."""
    parent = target.parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise RunFolderError(f"cannot make {parent}: {error.strerror}") from None
    try:
        os.rmdir(tempfile.mkdtemp(prefix=".workbench-probe-", dir=parent))
    except OSError as error:
        raise RunFolderError(f"cannot write in {parent}: {error.strerror}") from None
    return parent


def exchange(first: Path, second: Path) -> bool:
    """Swap two paths in one atomic rename; False where the system cannot."""
    renameat2 = getattr(ctypes.CDLL(None, use_errno=True), "renameat2", None)
    if renameat2 is None:
        return False
    paths = (os.fsencode(first), os.fsencode(second))
    if renameat2(AT_FDCWD, paths[0], AT_FDCWD, paths[1], RENAME_EXCHANGE) == 0:
        return True
    code = ctypes.get_errno()
    if code in (errno.EINVAL, errno.ENOSYS, errno.ENOTSUP):
        return False
    raise OSError(code, os.strerror(code), str(second))


def _open_lock(path: Path) -> TextIO:
    try:
        return path.open("a+", encoding="utf-8")
    except OSError as error:
        raise RunFolderError(f"cannot make the lock {path}: {error.strerror}") from None


@contextmanager
def run_lock(target: Path) -> Iterator[None]:
    """Hold the run folder's lock for the block; refuse when another process holds it."""
    target = run_folder_path(target)
    writable_parent(target)
    path = sibling(target, "lock")
    while True:
        handle = _open_lock(path)
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as error:
            handle.seek(0)
            holder = handle.read().strip() or "another process"
            handle.close()
            if error.errno not in (errno.EAGAIN, errno.EACCES):
                raise
            raise RunFolderError(
                f"{target} is being written by another workbench run ({holder}); wait for it "
                "to finish or choose another output folder"
            ) from None
        if path.exists() and os.stat(path).st_ino == os.fstat(handle.fileno()).st_ino:
            break
        handle.close()  # the holder before us removed the file between our open and lock
    try:
        handle.truncate(0)
        handle.write(f"process {os.getpid()}\n")
        handle.flush()
        yield
    finally:
        path.unlink(missing_ok=True)
        handle.close()


def recover(target: Path) -> None:
    """Clean up after runs killed while writing `target` (the caller holds its lock)."""
    target = run_folder_path(target)
    previous = sibling(target, "previous")
    if previous.exists():
        if target.exists():
            shutil.rmtree(previous)
        else:
            os.rename(previous, target)
    for staging in target.parent.glob(f".{target.name}.staging-*"):
        shutil.rmtree(staging, ignore_errors=True)


def _reports_of(run: Path) -> Callable[[str, list[str]], list[str]]:
    """A copytree filter leaving out the run's report and report temp folders."""

    def ignored(folder: str, names: list[str]) -> list[str]:
        if Path(folder) != run:
            return []
        return [name for name in names if name == "report" or name.startswith(".report-")]

    return ignored


class RunTransaction:
    """The staging folder of one run into `target`; `commit` puts it in the target's place."""

    def __init__(self, target: Path, start_from_target: bool) -> None:
        self.target = target
        self.staging = sibling(target, f"staging-{os.getpid()}")
        self.committed = False
        if start_from_target and target.is_dir():
            # A copy, not links: a plugin may rewrite a file in place. Not the report, which
            # any stage's re-run makes stale.
            shutil.copytree(target, self.staging, ignore=_reports_of(target), symlinks=True)
        else:
            self.staging.mkdir()

    def commit(self) -> None:
        """Replace the target by the staging folder; the run's files land all at once."""
        if self.target.exists() and exchange(self.staging, self.target):
            self.committed = True
            shutil.rmtree(self.staging, ignore_errors=True)  # now the earlier run
            return
        previous = sibling(self.target, "previous")
        if self.target.exists():
            os.rename(self.target, previous)
        os.rename(self.staging, self.target)
        self.committed = True
        shutil.rmtree(previous, ignore_errors=True)

    def keep_attempt(self, log: str) -> Path:
        """Move the uncommitted attempt to `<name>.failed/` with its error.log; its path."""
        kept = failed_attempt(self.target)
        shutil.rmtree(kept, ignore_errors=True)
        (self.staging / ERROR_LOG).write_text(log, encoding="utf-8")
        os.rename(self.staging, kept)
        return kept


@contextmanager
def run_transaction(target: Path, start_from_target: bool = False) -> Iterator[RunTransaction]:
    """Lock `target`, clean up after killed runs, and give the block a staging folder (a copy
    of the target's run when `start_from_target`). The block calls `commit()` once its run is
    whole; if it raises before, the target is untouched and the attempt kept (`keep_attempt`),
    and the exception carries `attempt`, the kept folder, and a note saying where it is."""
    target = run_folder_path(target)
    check_target(target)
    with run_lock(target):
        recover(target)
        transaction = RunTransaction(target, start_from_target)
        try:
            yield transaction
        except BaseException as error:
            if transaction.committed:
                raise
            if isinstance(error, WorkbenchError):
                _name_the_run_folder(error, transaction)
            with suppress(OSError):
                kept = transaction.keep_attempt(describe(error))
                error.attempt = kept  # type: ignore[attr-defined]
                error.add_note(f"{target} was left as it was; this attempt is in {kept}")
            raise
        finally:
            if not transaction.committed:
                shutil.rmtree(transaction.staging, ignore_errors=True)


def _name_the_run_folder(error: WorkbenchError, transaction: RunTransaction) -> None:
    """The stages worked in the staging folder; the message names the run folder instead."""
    staging, target = str(transaction.staging), str(transaction.target)
    error.args = tuple(
        argument.replace(staging, target) if isinstance(argument, str) else argument
        for argument in error.args
    )


def describe(error: BaseException) -> str:
    """What error.log says: the message of a WorkbenchError, else the whole traceback."""
    if isinstance(error, WorkbenchError):
        return f"{error}\n"
    if isinstance(error, KeyboardInterrupt):
        return "terminated\n" if isinstance(error, Terminated) else "interrupted\n"
    return "".join(traceback.format_exception(error))
