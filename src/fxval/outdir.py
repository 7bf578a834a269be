"""Everything fxval writes for a user follows one rule, owned by this module.

**The rule.** fxval creates new paths, and replaces only a file or a folder it wrote itself; it never
writes through a symbolic link, never writes over one of the command's inputs, writes atomically, and
checks all of that (and that the place is writable) before anything renders, with one line and exit
status 2 when it refuses. :data:`WRITERS` lists every command and option that writes, with the rule each
follows; ``tests/test_writers.py`` walks that table and the command line, so that no option escapes it.

**Folders** (``fxval run|sweep --out``, ``fxval compare --out``, ``pytest --fxval-report``;
:class:`OutputFolder`) are replaced whole. Such a folder holds a marker, ``.fxval-output.json``, that lists
every file fxval wrote there with its SHA-256. A folder holding a valid marker of the same kind and
nothing else, each file as fxval wrote it, an empty folder, or a path that does not exist yet may be
given; anything else is refused:

* a folder holding any file the marker does not list (a user's notes beside a report, at any depth), or
  a folder (empty or not) that holds no listed file, a listed file whose content is no longer what fxval
  wrote (a user's edit of its ``index.html``) or whose SHA-256 the marker does not record, a
  symbolic link or anything that is not a plain file or folder at any depth (fxval writes neither), or a
  non-empty folder without a valid marker (fail closed: a report of a version of fxval that wrote no
  marker is refused too; delete it yourself, or give another folder);
* a marker whose listed names are not plain relative paths (``..``, absolute paths, empty parts);
* the current folder, one of its parents, the home folder or ``/``, even when empty;
* a file, a symbolic link (to anything), or something that is not a folder;
* a folder that holds one of the command's inputs (compared by real path), or whose parent cannot be
  written.

The new folder is assembled in a staging folder beside the target (``.fxval-stage-*``, holding the
marker from its first moment) and moved into place at the end, under an exclusive lock (``flock``) of the
parent folder: the previous report is renamed aside, the new one renamed in, the old one removed. Two
runs given the same ``--out`` at once therefore both finish, each with a whole report, and the later one
wins. A staging folder is removed when its run fails or is interrupted (SIGINT, SIGTERM); one left by a
run that was killed (SIGKILL) is removed by the next run into the same place, once its process is gone,
and only when fxval's per-user registry of stages (:func:`stage_registry_dir`) records that folder with
the token its marker holds: a user's folder that merely looks like a stage is never removed.

**Single files** (``fxval scene --preview``, ``--junit-xml``; :func:`check_output_file`) are written
to a new path, or over a file that carries fxval's own mark; any other existing file, a folder, a link,
a path inside an output folder fxval replaces whole, or one of the command's inputs is refused. How
fxval knows it wrote a file: a PNG carries a ``tEXt`` chunk ``fxval-output`` naming what it is
(:func:`png_mark`, :func:`png_written_by_fxval`; read from the chunks before the image data, so nothing
is decoded); a JUnit file a property ``fxval.writer`` (:func:`fxval.junit.written_by_fxval`). Baselines
(``fxval approve``) are recognised by the header attribute of their EXR and by their JSON record
(:mod:`fxval.baselines`), approved metrics by their format (:mod:`fxval.approved`).

All "is inside" and "is the same as" checks compare real paths (:func:`real_path`), so a link to a parent
folder cannot smuggle a file into a folder that fxval replaces.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
import os
import secrets
import shutil
import stat
import warnings
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

from fxval.errors import InputError
from fxval.files import apply_umask_to_dir, atomic_write_bytes
from fxval.processes import keep_on_forced_exit, remove_on_forced_exit

MARKER = ".fxval-output.json"
MARKER_FORMAT = 1
PNG_MARK_KEY = "fxval-output"  # the tEXt chunk of every PNG fxval writes as a file of its own


def _refuse(option: str, path: Path, why: str) -> InputError:
    return InputError(f"{option} {path}: {why}")


def real_path(path) -> Path:
    """``path`` absolute with every symbolic link resolved (as far as it exists): what "the same file" and
    "inside a folder" are decided on."""
    return Path(os.path.realpath(os.path.abspath(path)))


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


def check_writable_folder(folder: Path, *, option: str, shown: Path | None = None) -> None:
    """Raise :class:`InputError` unless fxval can write in ``folder``: it is a writable folder, or the
    nearest part of it that exists is one (so that the rest can be made). ``shown`` is the path the
    message names (the option's value)."""
    folder = Path(os.path.abspath(folder))
    shown = folder if shown is None else shown
    for part in [folder, *folder.parents]:
        if part.is_symlink() and not part.exists():
            raise _refuse(option, shown, f"{part} is a broken symbolic link")
        if not part.exists():
            continue
        if not part.is_dir():
            what = "a file, not a folder" if part.is_file() else "not a folder"
            raise _refuse(option, shown, f"{part} is {what}, so nothing can be written there; give another path")
        if not os.access(part, os.W_OK | os.X_OK):
            raise _refuse(option, shown, f"{part} is not writable; give a path in a folder you can write")
        return


def _valid_name(name) -> bool:
    """A marker's entry: a plain relative POSIX path inside the folder (no '..', absolute or empty part)."""
    if not isinstance(name, str) or not name or "\\" in name or "\x00" in name or name.startswith("/"):
        return False
    return all(part not in ("", ".", "..") for part in name.split("/"))


def _read_marker(folder: Path, kind: str | None) -> dict[str, str | None] | None:
    """The files that the folder's marker says fxval wrote, each with its SHA-256 as written (None in a
    marker that records none), or None without a valid marker of ``kind`` (of any kind for None)."""
    marker = folder / MARKER
    try:
        if not stat.S_ISREG(marker.lstat().st_mode):  # a link or a folder is no marker of fxval's
            return None
        doc = json.loads(marker.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    kind_ok = isinstance(doc, dict) and (doc.get("kind") == kind if kind is not None
                                         else isinstance(doc.get("kind"), str))
    if not (kind_ok and doc.get("fxval_output") == MARKER_FORMAT
            and isinstance(doc.get("files"), list) and all(_valid_name(f) for f in doc["files"])):
        return None
    digests = doc.get("sha256", {})
    if not (isinstance(digests, dict) and all(isinstance(v, str) for v in digests.values())
            and set(digests) <= set(doc["files"])):
        return None
    return {name: digests.get(name) for name in doc["files"]}


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _changed(folder: Path, listed: dict[str, str | None]) -> list[str]:
    """The listed files that are present and not provably as fxval wrote them: their content differs from the
    recorded SHA-256 (a user's edit of a report's file), or the marker records no digest for them (a marker
    of an older format, or one a user wrote, proves nothing about the file it names)."""
    changed = []
    for name, digest in sorted(listed.items()):
        path = folder / name
        if not (path.exists() or path.is_symlink()):
            continue
        if digest is None or not path.is_file() or _sha256(path) != digest:
            changed.append(name)
    return changed


def _folders_under(folder: Path) -> set[str]:
    """Every folder below ``folder`` (not ``folder`` itself), as relative POSIX paths."""
    found = set()
    for root, dirs, _files in os.walk(folder):
        rel = Path(root).relative_to(folder)
        for name in dirs:
            if not (Path(root) / name).is_symlink():
                found.add((rel / name).as_posix())
    return found


def _parents_of(names: Iterable[str]) -> set[str]:
    """Every folder that the relative POSIX paths ``names`` lie in (the root not counted)."""
    parents = set()
    for name in names:
        parts = name.split("/")[:-1]
        parents.update("/".join(parts[:i]) for i in range(1, len(parts) + 1))
    return parents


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


def _not_plain(folder: Path, names: Iterable[str]) -> list[str]:
    """The entries of ``names`` (below ``folder``) that are not plain files: links, pipes, devices."""
    odd = []
    for name in names:
        try:
            mode = (folder / name).lstat().st_mode
        except OSError:
            continue
        if not stat.S_ISREG(mode):
            odd.append(name)
    return sorted(odd)


def _listing(names: list[str]) -> str:
    return ", ".join(names[:3]) + (f" and {len(names) - 3} more" if len(names) > 3 else "")


def check_replaceable(path: Path, *, option: str = "--out", kind: str = "report",
                      inputs: Iterable = ()) -> None:
    """Raise :class:`InputError` unless fxval may create or replace the folder ``path`` (rules above);
    ``inputs`` are the command's input files, which must not lie inside it."""
    path = Path(os.path.abspath(path))
    if path.is_symlink():
        raise _refuse(option, path, "is a symbolic link; give a folder path that is not a link")
    real = real_path(path)
    why = _protected(real)
    if why:
        raise _refuse(option, path, f"{why}; fxval replaces its output folder whole: give a folder of its own")
    for given in inputs:
        if given is not None and real_path(given).is_relative_to(real):
            raise _refuse(option, path, f"holds the input {given}, and fxval replaces this folder whole; give "
                                        "another folder")
    check_writable_folder(path.parent, option=option, shown=path)
    if not path.exists():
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
    if listed is None:
        raise _refuse(option, path, f"is not empty and holds no valid {MARKER} of fxval, so fxval cannot tell "
                                    "its own files from yours; give a new or empty folder (an old report of "
                                    "fxval: delete it yourself)")
    found = _files_under(path)
    odd = _not_plain(path, found)
    if odd:
        raise _refuse(option, path, f"holds links or special files ({_listing(odd)}), which fxval never "
                                    "writes; move them away or give another folder")
    # A folder holding no file fxval listed is not fxval's either (a user's empty folder inside a report).
    foreign = sorted((found - set(listed) - {MARKER})
                     | (_folders_under(path) - _parents_of(name for name in listed if name in found)))
    if foreign:
        raise _refuse(option, path, f"holds files fxval did not write ({_listing(foreign)}); move them away or "
                                    "give another folder")
    changed = _changed(path, listed)
    if changed:
        raise _refuse(option, path, f"holds files changed since fxval wrote them ({_listing(changed)}); move "
                                    "them away or give another folder")


def output_folder_around(path) -> Path | None:
    """The output folder of fxval (one holding a valid marker, of any kind) that ``path`` is or lies inside,
    by real paths, or None."""
    real = real_path(path)
    for folder in [real, *real.parents]:
        if _read_marker(folder, None) is not None:
            return folder
    return None


def check_baselines_folder(folder: Path, *, option: str, cache_root: Path | None = None,
                           output_folders: Iterable[tuple[str, Path | None]] = ()) -> None:
    """Raise :class:`InputError` unless approved baselines may be written into ``folder``: never into (or
    below) an output folder of fxval, which a later run replaces whole and would then refuse as holding
    files it did not write, nor into the render cache, nor into an output folder this command writes.

    Parameters
    ----------
    folder : Path
        The baselines folder (it may not exist yet).
    option : str
        The option that names it, for the message ("--baselines").
    cache_root : Path, optional
        The local folder of the render cache in use.
    output_folders : iterable of (option, path)
        Output folders this same command replaces whole (``--fxval-report``), existing or not.
    """
    real = real_path(folder)
    holder = output_folder_around(folder)
    if holder is not None:
        raise _refuse(option, Path(folder), f"is inside {holder}, an output folder of fxval that a later run "
                                            "replaces whole; keep baselines in a folder of their own")
    if cache_root is not None and real.is_relative_to(real_path(cache_root)):
        raise _refuse(option, Path(folder), f"is inside the render cache {cache_root}; keep baselines in a "
                                            "folder of their own")
    for output_option, output in output_folders:
        if output is not None and real.is_relative_to(real_path(output)):
            raise _refuse(option, Path(folder), f"is inside the folder of {output_option} {output}, which fxval "
                                                "replaces whole; keep baselines in a folder of their own")


def png_mark(kind: str):
    """The PNG ``tEXt`` chunk (a Pillow ``PngInfo``) that marks a PNG as fxval's own ``kind`` of file."""
    from PIL.PngImagePlugin import PngInfo

    info = PngInfo()
    info.add_text(PNG_MARK_KEY, kind)
    return info


def png_written_by_fxval(path: Path, kind: str) -> bool:
    """Whether ``path`` is a PNG that fxval wrote as ``kind`` (its ``tEXt`` chunk, read without decoding
    the image: a hostile file costs nothing here)."""
    from PIL import Image

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            with Image.open(path, formats=["PNG"]) as image:
                return image.info.get(PNG_MARK_KEY) == kind
    except Exception:  # noqa: BLE001 - not a PNG, a broken one, a bomb: not one fxval wrote
        return False


def check_output_file(path: Path, *, option: str, written_by_fxval: Callable[[Path], bool], what: str,
                      inputs: Iterable = (), folders: Iterable[tuple[str, Path]] = ()) -> Path:
    """The absolute path fxval may write the single file ``path`` to, or :class:`InputError`.

    Parameters
    ----------
    path : Path
        The file the option names.
    option : str
        The option, for the message ("--preview").
    written_by_fxval : callable
        Whether an existing file carries fxval's mark of this kind of file (only such a file is replaced).
    what : str
        What the file is, for the message ("preview PNG").
    inputs : iterable of path
        The command's inputs: never written over (real paths compared).
    folders : iterable of (option, path)
        Output folders fxval replaces whole: the file must not lie inside one (real paths compared).
    """
    target = Path(os.path.abspath(path))
    if target.is_symlink():
        raise _refuse(option, target, "is a symbolic link; fxval never writes through a link: give the path "
                                      "of a file")
    real = real_path(target)
    for given in inputs:
        if given is not None and real_path(given) == real:
            raise _refuse(option, target, f"is an input of this command ({given}); give another path")
    for folder_option, folder in folders:
        if folder is not None and real.is_relative_to(real_path(folder)):
            raise _refuse(option, target, f"is inside the folder of {folder_option} {folder}, which fxval "
                                          "replaces whole; give a path outside it")
    if target.exists():
        if not target.is_file():
            raise _refuse(option, target, "exists and is not a file")
        if not written_by_fxval(target):
            raise _refuse(option, target, f"exists and is not a {what} fxval wrote; fxval replaces only its "
                                          "own: give a new path or move the file away")
    check_writable_folder(target.parent, option=option, shown=target)
    return target


def write_output_file(path: Path, data: bytes, **rule) -> Path:
    """:func:`check_output_file` again (the place may have changed while fxval rendered), then write
    ``data`` atomically; returns the path written."""
    target = check_output_file(path, **rule)
    atomic_write_bytes(target, data)
    return target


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


def stage_registry_dir() -> Path:
    """The per-user folder where fxval records each staging folder it creates (one small file per stage),
    outside any folder of the user's: only what is recorded there is ever cleaned up as a stale stage."""
    import platformdirs

    return Path(platformdirs.user_state_dir("fxval")) / "stages"


def _stage_record_path(stage: Path) -> Path:
    key = hashlib.sha256(str(real_path(stage)).encode("utf-8", "surrogateescape")).hexdigest()[:32]
    return stage_registry_dir() / f"{key}.json"


def register_stage(stage: Path, token: str) -> Path | None:
    """Record that this process made the staging folder ``stage`` (its real path, this pid, and ``token``,
    which the stage's marker also holds); returns the record's path, or None where the per-user state folder
    cannot be written (the run goes on; a stage it leaves when killed is then not cleaned up for it)."""
    record = _stage_record_path(stage)
    doc = {"path": str(real_path(stage)), "token": token, "pid": os.getpid()}
    try:
        record.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_bytes(record, json.dumps(doc).encode())
    except OSError:
        return None
    remove_on_forced_exit(record)
    return record


def make_stage(target: Path, token: str, *, role: str = "") -> Path:
    """Create a new staging folder beside ``target`` (removed on a forced exit), recorded in the registry
    before it exists, so that no moment is left in which a killed run's stage is unknown to the cleaner."""
    for _attempt in range(100):
        stage = target.parent / f"{_stage_prefix(target)}{os.getpid()}-{role}{secrets.token_hex(4)}"
        if stage.exists() or stage.is_symlink():
            continue
        register_stage(stage, token)
        try:
            os.mkdir(stage, 0o700)
        except FileExistsError:
            unregister_stage(stage)
            continue
        except OSError:
            unregister_stage(stage)
            raise
        remove_on_forced_exit(stage)
        return stage
    raise FileExistsError(f"no free staging name beside {target}")


def unregister_stage(stage: Path) -> None:
    """Forget the record of ``stage`` (it landed or was removed)."""
    record = _stage_record_path(stage)
    with contextlib.suppress(OSError):
        record.unlink()
    keep_on_forced_exit(record)


def _stage_token(stage: Path) -> str | None:
    try:
        if not stat.S_ISREG((stage / MARKER).lstat().st_mode):
            return None
        token = json.loads((stage / MARKER).read_text(encoding="utf-8")).get("stage_token")
    except (OSError, ValueError, AttributeError):
        return None
    return token if isinstance(token, str) and token else None


def _recorded_by_fxval(stage: Path) -> dict | None:
    """The registry's record of ``stage`` when fxval made it: same real path, same token as its marker."""
    try:
        doc = json.loads(_stage_record_path(stage).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not (isinstance(doc, dict) and doc.get("path") == str(real_path(stage)) and isinstance(doc.get("pid"), int)
            and isinstance(doc.get("token"), str) and doc["token"]):
        return None
    # The token in its marker, or an empty folder: one killed between being made and its marker's writing.
    with contextlib.suppress(OSError):
        if doc["token"] == _stage_token(stage) or not os.listdir(stage):
            return doc
    return None


def remove_stale_stages(target: Path) -> list[Path]:
    """Remove staging folders beside ``target`` left by runs that were killed; returns what was removed.

    Only folders that fxval's registry (:func:`stage_registry_dir`) records at that real path, with the
    token the folder's marker holds, whose process is gone: a folder that merely looks like a stage (its
    name, a marker) is a user's and stays.
    """
    removed = []
    prefix = _stage_prefix(target)
    with contextlib.suppress(OSError):
        for entry in target.parent.iterdir():
            if not entry.name.startswith(prefix) or entry.is_symlink() or not entry.is_dir():
                continue
            record = _recorded_by_fxval(entry)
            if record is None or _pid_alive(record["pid"]):
                continue
            shutil.rmtree(entry, ignore_errors=True)
            if not entry.exists():
                unregister_stage(entry)
                removed.append(entry)
    return removed


@contextlib.contextmanager
def folder_lock(folder: Path):
    """An exclusive ``flock`` of ``folder`` for the block: output folders land under it, and the render
    cache's store takes the same lock for its own entries."""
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

    def __init__(self, path: Path, *, option: str = "--out", kind: str = "report", inputs: Iterable = ()):
        self.target = Path(os.path.abspath(path))
        self.option = option
        self.kind = kind
        self.inputs = tuple(inputs)
        check_replaceable(self.target, option=option, kind=kind, inputs=self.inputs)
        self.staging: Path | None = None
        self._token: str | None = None  # the stage's token, in its marker and in fxval's registry of stages

    def __enter__(self) -> "OutputFolder":
        self.stage()
        return self

    def __exit__(self, *exc) -> None:
        self.discard()

    def stage(self) -> Path:
        if self.staging is None:
            try:
                self.target.parent.mkdir(parents=True, exist_ok=True)
                remove_stale_stages(self.target)
                self._token = secrets.token_hex(16)
                self.staging = make_stage(self.target, self._token)
                apply_umask_to_dir(self.staging)
                self._write_marker(set())
            except OSError as err:
                raise _refuse(self.option, self.target, f"cannot create the folder ({err.strerror or err})") from None
        return self.staging

    def _write_marker(self, files: set[str], digests: dict[str, str] | None = None) -> None:
        doc = {"fxval_output": MARKER_FORMAT, "kind": self.kind, "files": sorted(files),
               "sha256": dict(sorted((digests or {}).items())), "stage_token": self._token}
        atomic_write_bytes(self.staging / MARKER, (json.dumps(doc, indent=0) + "\n").encode())

    def land(self) -> Path:
        """Move the staged folder onto the target (replacing fxval's previous one) and return the target."""
        if self.staging is None:
            raise RuntimeError("nothing staged")
        files = _files_under(self.staging) - {MARKER}
        self._write_marker(files, {name: _sha256(self.staging / name) for name in files})
        with folder_lock(self.target.parent):
            check_replaceable(self.target, option=self.option, kind=self.kind, inputs=self.inputs)  # still ours
            old = None
            if self.target.exists():
                # The record and the marker let a later run clean this aside-folder up if this process dies
                # right here.
                old_token = secrets.token_hex(16)
                old = make_stage(self.target, old_token, role="old-")
                keep_on_forced_exit(old)  # it holds the previous report until the new one is in place
                (old / MARKER).write_text(json.dumps({"fxval_output": MARKER_FORMAT, "kind": self.kind,
                                                      "files": [], "stage_token": old_token}))
                os.replace(self.target, old / "previous")
            os.replace(self.staging, self.target)
            unregister_stage(self.staging)
            keep_on_forced_exit(self.staging)
            self.staging = None
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
            unregister_stage(old)
        return self.target

    def discard(self) -> None:
        if self.staging is not None:
            shutil.rmtree(self.staging, ignore_errors=True)
            unregister_stage(self.staging)
            keep_on_forced_exit(self.staging)
            self.staging = None


# --------------------------------------------------------------------------
# The table of writers
# --------------------------------------------------------------------------


@dataclass(frozen=True)
class Writer:
    """One command and option that writes, how to invoke it, and the rule it follows.

    ``argv`` is a cheap invocation (after ``fxval``, or after ``python -m pytest`` when ``command`` is
    "pytest"), with ``{tmp}`` for a scratch folder; ``target`` is the path it creates or replaces;
    ``needs`` are the input files the invocation reads (made by whoever runs it: ``.png`` images, ``.py``
    test files); ``shape`` is "folder" (replaced whole, :class:`OutputFolder`), "file" (one file,
    :func:`check_output_file`), "baseline" (named files in a folder, :mod:`fxval.baselines` and
    :mod:`fxval.approved`) or "store" (the render cache, :mod:`fxval.store`).
    """

    command: str
    option: str
    shape: str
    argv: tuple[str, ...]
    target: str
    rule: str
    needs: tuple[str, ...] = ()


_TINY_RUN = ("--effects", "shading", "--res", "64x36", "--quiet")
_TINY_SWEEP = ("shadows", "--variant", "hard", "--param", "depth_bias=1", "--res", "64x36", "--quiet")
_FOLDER_RULE = ("a new or empty folder, or one fxval wrote (its marker lists every file in it and nothing "
                "else is there); replaced whole and atomically, never the current, a parent, the home or the "
                "root folder, never a link, never a folder holding an input")
_BASELINE = "shading-blinn_phong-calibration-64x36"

WRITERS: tuple[Writer, ...] = (
    Writer("run", "--out", "folder", ("run", *_TINY_RUN, "--out", "{tmp}/out"), "{tmp}/out", _FOLDER_RULE),
    Writer("run", "--junit-xml", "file", ("run", *_TINY_RUN, "--out", "{tmp}/out", "--junit-xml", "{tmp}/j.xml"),
           "{tmp}/j.xml", "a new file, or a JUnit file fxval wrote (property fxval.writer); never inside --out "
           "(real paths), never a link"),
    Writer("run", "--cache", "store", ("run", *_TINY_RUN, "--out", "{tmp}/out", "--cache", "{tmp}/cache"),
           "{tmp}/cache", "a folder (made when missing) that must be writable; fxval writes only its own "
           "entries under renders/ and claims/ in it, never a file given as the folder, never through a link "
           "below it, never inside an output folder of fxval (or --out)"),
    Writer("sweep", "--out", "folder", ("sweep", *_TINY_SWEEP, "--out", "{tmp}/out"), "{tmp}/out", _FOLDER_RULE),
    Writer("sweep", "--junit-xml", "file",
           ("sweep", *_TINY_SWEEP, "--out", "{tmp}/out", "--junit-xml", "{tmp}/j.xml"), "{tmp}/j.xml",
           "as run --junit-xml"),
    Writer("sweep", "--cache", "store", ("sweep", *_TINY_SWEEP, "--out", "{tmp}/out", "--cache", "{tmp}/cache"),
           "{tmp}/cache", "as run --cache"),
    Writer("compare", "--out", "folder", ("compare", "{tmp}/a.png", "{tmp}/b.png", "--out", "{tmp}/cmp"),
           "{tmp}/cmp", _FOLDER_RULE, needs=("a.png", "b.png")),
    Writer("scene", "--preview", "file", ("scene", "calibration", "--res", "64x36", "--preview", "{tmp}/p.png"),
           "{tmp}/p.png", "a new file, or a preview PNG fxval wrote (its tEXt chunk fxval-output); never the "
           "scene file, never a link"),
    Writer("scene", "--preview", "file", ("scene", "calibration", "--res", "64x36"), "{tmp}/scene-preview.png",
           "without --preview: scene-preview.png in the current folder, by the same rule"),
    Writer("approve", "--baselines", "baseline",
           ("approve", "shading", "blinn_phong", "--scene", "calibration", "--res", "64x36", "--baselines", "{tmp}/b"),
           f"{{tmp}}/b/{_BASELINE}.exr", "writes NAME.exr and NAME.json into the folder (made when missing): a new "
           "baseline, or one fxval wrote (the EXR's fxval_baseline attribute, the JSON's record); never a link, "
           "never in (or below) an output folder of fxval or the render cache"),
    Writer("approve", "--baselines", "baseline",
           ("approve", "--metrics", "shading", "blinn_phong", "--res", "64x36", "--quiet", "--baselines", "{tmp}/b"),
           "{tmp}/b/approved-metrics.json", "with --metrics: approved-metrics.json in the folder: a new file or "
           "one of fxval's format; the folder is checked writable before anything renders"),
    Writer("approve", "--cache", "store",
           ("approve", "--metrics", "shading", "blinn_phong", "--res", "64x36", "--quiet", "--baselines", "{tmp}/b",
            "--cache", "{tmp}/cache"), "{tmp}/cache", "as run --cache"),
    Writer("pytest", "--fxval-report", "folder", ("--fxval-report", "{tmp}/out", "{tmp}/test_nothing.py"),
           "{tmp}/out", _FOLDER_RULE, needs=("test_nothing.py",)),
    Writer("pytest", "--fxval-cache", "store", ("--fxval-cache", "{tmp}/cache", "{tmp}/test_nothing.py"),
           "{tmp}/cache", "as run --cache; checked before any test runs", needs=("test_nothing.py",)),
    Writer("pytest", "--fxval-baselines", "baseline",
           ("--fxval-approve", "--fxval-baselines", "{tmp}/b", "{tmp}/test_nothing.py"),
           "{tmp}/b/approved-metrics.json", "with --fxval-approve: as fxval approve (metrics and images)",
           needs=("test_nothing.py",)),
)

# The options that take a value and write nothing, and why: with WRITERS, every option of the command line
# that takes a text value is in one of the two (tests/test_writers.py), so a new one cannot skip the rule.
READS_ONLY: dict[tuple[str, str], str] = {
    **{(cmd, opt): "names" for cmd, opt in [("run", "--effects"), ("run", "--variants"), ("sweep", "effect"),
                                            ("sweep", "--variant"), ("approve", "effect"), ("approve", "variant")]},
    **{(cmd, "--scene"): "a scene, read" for cmd in ("run", "sweep", "approve")},
    ("scene", "scene"): "the scene, read",
    **{(cmd, "--res"): "a resolution" for cmd in ("run", "sweep", "approve", "scene")},
    **{(cmd, "--threshold"): "bounds" for cmd in ("run", "sweep")},
    **{(cmd, "--param"): "parameter values" for cmd in ("sweep", "approve")},
    **{(cmd, "--cluster"): "a scheduler's address" for cmd in ("run", "sweep")},
    **{(cmd, "--baselines"): "approved baselines, only read by a run" for cmd in ("run", "sweep")},
    ("run", "--compare-to"): "an earlier report, only read (one that cannot be read is a warning)",
    ("compare", "ref"): "an image, read", ("compare", "test"): "an image, read", ("compare", "--mask"): "an image, read",
    ("diff", "old"): "a report, read", ("diff", "new"): "a report, read",
    ("effects", "--results"): "an earlier run's report, read",
    **{("pytest", flag): "not a path" for flag in ("--fxval-quality", "--fxval-cluster", "--fxval-workers",
                                                   "--fxval-jobs", "--fxval-threshold")},
}
