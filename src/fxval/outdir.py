"""Output folders: fxval replaces only a folder it made itself, and lands it atomically.

A folder fxval writes (a report of ``fxval run`` / ``fxval sweep`` / ``pytest --fxval-report``) holds a
marker, ``.fxval-output.json``, that lists every file fxval wrote there. Such a folder, an empty folder
or a path that does not exist yet may be given as ``--out``; anything else is refused before anything is
rendered or written, with one line and exit status 2:

* a folder holding any file the marker does not list (a user's notes beside a report, a project, another
  tool's output), or a non-empty folder without the marker (a report of fxval before the marker counts
  as its own when it holds a ``results.json`` of fxval's schema and only the files a report has);
* the current folder, one of its parents, the home folder or ``/``, even when empty;
* a file, a symbolic link (to anything), or something that is not a folder.

The new folder is assembled in a staging folder beside the target (``.fxval-stage-*``, holding the
marker from its first moment) and moved into place at the end, under an exclusive lock (``flock``) of the
parent folder: the previous report is renamed aside, the new one renamed in, the old one removed. Two
runs given the same ``--out`` at once therefore both finish, each with a whole report, and the later one
wins. A staging folder is removed when its run fails or is interrupted (SIGINT, SIGTERM); one left by a
run that was killed (SIGKILL) is removed by the next run into the same place, once its process is gone.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
import os
import shutil
import tempfile
from pathlib import Path

from fxval.errors import InputError
from fxval.files import apply_umask_to_dir, atomic_write_bytes
from fxval.processes import keep_on_forced_exit, remove_on_forced_exit

MARKER = ".fxval-output.json"
MARKER_FORMAT = 1
# What a report folder of fxval before the marker held (results.json schema 1 and 2).
_LEGACY_REPORT_ENTRIES = {"index.html", "results.json", "cases", "references", "effects", "sweep"}


def _refuse(option: str, path: Path, why: str) -> InputError:
    return InputError(f"{option} {path}: {why}")


def _protected(resolved: Path) -> str | None:
    """Why ``resolved`` may never be replaced, or None."""
    cwd = Path.cwd().resolve()
    if resolved == cwd:
        return "is the current folder"
    if resolved in cwd.parents:
        return "is a parent of the current folder"
    with contextlib.suppress(RuntimeError, KeyError):
        if resolved == Path.home().resolve():
            return "is the home folder"
    if resolved == Path(resolved.anchor):
        return "is the root folder"
    return None


def _read_marker(folder: Path, kind: str) -> set[str] | None:
    """The files that the folder's marker says fxval wrote, or None without a valid marker of ``kind``."""
    try:
        doc = json.loads((folder / MARKER).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not (isinstance(doc, dict) and doc.get("fxval_output") == MARKER_FORMAT and doc.get("kind") == kind
            and isinstance(doc.get("files"), list) and all(isinstance(f, str) for f in doc["files"])):
        return None
    return set(doc["files"])


def _files_under(folder: Path) -> set[str]:
    """Every entry below ``folder`` that is not a folder (files, links, ...), as relative POSIX paths."""
    found = set()
    for root, dirs, files in os.walk(folder):
        rel = Path(root).relative_to(folder)
        for name in files:
            found.add((rel / name).as_posix())
        for name in dirs:  # os.walk does not descend into links to folders: count them as foreign entries
            if (Path(root) / name).is_symlink():
                found.add((rel / name).as_posix())
    return found


def _is_legacy_report(folder: Path) -> bool:
    try:
        doc = json.loads((folder / "results.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    entries = set(os.listdir(folder))
    return (isinstance(doc, dict) and isinstance(doc.get("schema_version"), int) and isinstance(doc.get("cases"), list)
            and entries <= _LEGACY_REPORT_ENTRIES and not any((folder / e).is_symlink() for e in entries))


def check_replaceable(path: Path, *, option: str = "--out", kind: str = "report") -> None:
    """Raise :class:`InputError` unless fxval may create or replace the folder ``path`` (rules above)."""
    path = Path(os.path.abspath(path))
    if path.is_symlink():
        raise _refuse(option, path, "is a symbolic link; give a folder path that is not a link")
    why = _protected(path.resolve())
    if why:
        raise _refuse(option, path, f"{why}; fxval replaces its output folder whole: give a folder of its own")
    if not path.exists():
        for parent in path.parents:  # the part of the path that exists must be a folder
            if parent.exists():
                if not parent.is_dir():
                    raise _refuse(option, path, f"{parent} is not a folder")
                break
        return
    if not path.is_dir():
        raise _refuse(option, path, "is a file, not a folder; fxval writes a folder there")
    try:
        entries = os.listdir(path)
    except OSError as err:
        raise _refuse(option, path, f"cannot be read ({err.strerror})") from None
    if not entries:
        return
    listed = _read_marker(path, kind)
    if listed is not None:
        foreign = sorted(_files_under(path) - listed - {MARKER})
        if not foreign:
            return
        shown = ", ".join(foreign[:3]) + (f" and {len(foreign) - 3} more" if len(foreign) > 3 else "")
        raise _refuse(option, path, f"holds files fxval did not write ({shown}); move them away or give "
                                    "another folder")
    if kind == "report" and _is_legacy_report(path):
        return
    raise _refuse(option, path, "is a folder that fxval did not make and is not empty; fxval replaces its output "
                                "folder whole: give a new or empty folder")


def _stage_prefix(target: Path) -> str:
    # A short digest of the target's name: staging names stay short and unambiguous whatever it is called.
    digest = hashlib.sha256(target.name.encode("utf-8", "surrogateescape")).hexdigest()[:10]
    return f".fxval-stage-{digest}-"


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def remove_stale_stages(target: Path, kind: str) -> list[Path]:
    """Remove staging folders beside ``target`` left by runs that were killed; returns what was removed.

    Only folders with this target's staging prefix, holding fxval's staging marker, whose process is gone.
    """
    removed = []
    prefix = _stage_prefix(target)
    with contextlib.suppress(OSError):
        for entry in target.parent.iterdir():
            if not entry.name.startswith(prefix) or entry.is_symlink() or not entry.is_dir():
                continue
            try:
                pid = int(entry.name[len(prefix):].split("-", 1)[0])
            except (IndexError, ValueError):
                continue
            if _pid_alive(pid) or _read_marker(entry, kind) is None:
                continue
            shutil.rmtree(entry, ignore_errors=True)
            removed.append(entry)
    return removed


@contextlib.contextmanager
def _locked(folder: Path):
    fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)  # closing the descriptor releases the lock


class OutputFolder:
    """A folder that fxval (re)places whole: check, stage, land.

    ::

        out = OutputFolder(path, option="--out")   # checks now: InputError before anything renders
        with out:                                   # the staging folder; removed on error or interrupt
            write_files(out.staging)
            out.land()                              # the staging folder becomes ``path``
    """

    def __init__(self, path: Path, *, option: str = "--out", kind: str = "report"):
        self.target = Path(os.path.abspath(path))
        self.option = option
        self.kind = kind
        check_replaceable(self.target, option=option, kind=kind)
        self.staging: Path | None = None

    def __enter__(self) -> "OutputFolder":
        self.stage()
        return self

    def __exit__(self, *exc) -> None:
        self.discard()

    def stage(self) -> Path:
        if self.staging is None:
            try:
                self.target.parent.mkdir(parents=True, exist_ok=True)
                remove_stale_stages(self.target, self.kind)
                prefix = f"{_stage_prefix(self.target)}{os.getpid()}-"
                self.staging = Path(tempfile.mkdtemp(prefix=prefix, dir=self.target.parent))
                remove_on_forced_exit(self.staging)
                apply_umask_to_dir(self.staging)
                self._write_marker(set())
            except OSError as err:
                raise _refuse(self.option, self.target, f"cannot create the folder ({err.strerror or err})") from None
        return self.staging

    def _write_marker(self, files: set[str]) -> None:
        doc = {"fxval_output": MARKER_FORMAT, "kind": self.kind, "files": sorted(files)}
        atomic_write_bytes(self.staging / MARKER, (json.dumps(doc, indent=0) + "\n").encode())

    def land(self) -> Path:
        """Move the staged folder onto the target (replacing fxval's previous one) and return the target."""
        if self.staging is None:
            raise RuntimeError("nothing staged")
        self._write_marker(_files_under(self.staging) - {MARKER})
        with _locked(self.target.parent):
            check_replaceable(self.target, option=self.option, kind=self.kind)  # still ours, under the lock
            old = None
            if self.target.exists():
                old = Path(tempfile.mkdtemp(prefix=f"{_stage_prefix(self.target)}{os.getpid()}-old-",
                                            dir=self.target.parent))
                # The marker lets a later run clean this aside-folder up if this process dies right here.
                (old / MARKER).write_text(json.dumps({"fxval_output": MARKER_FORMAT, "kind": self.kind,
                                                      "files": []}))
                os.replace(self.target, old / "previous")
            os.replace(self.staging, self.target)
            keep_on_forced_exit(self.staging)
            self.staging = None
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
        return self.target

    def discard(self) -> None:
        if self.staging is not None:
            shutil.rmtree(self.staging, ignore_errors=True)
            keep_on_forced_exit(self.staging)
            self.staging = None
