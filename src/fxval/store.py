"""Where the render cache keeps its entries: a local folder (the default) or any fsspec URL.

A location is a folder path (``~/.cache/fxval``, today's layout: ``renders/KK/KEY.npz`` and, written last,
``renders/KK/KEY.json``) or a URL that fsspec opens (``s3://bucket/prefix``, ``gs://...``, ``file://...``;
credentials and endpoints come from fsspec's own configuration: ``FSSPEC_S3_ENDPOINT_URL``,
``AWS_ACCESS_KEY_ID``, ``~/.config/fsspec``). A remote entry is one object, ``renders/KK/KEY.entry``: a JSON
record line (the entry's key, the digest of the arrays and the render's info) followed by the arrays
(``.npz``), so one read gets a whole entry and one write makes it.

Every entry is verified on read (:func:`verified`): a record that is not a JSON object, names another key,
or whose digest does not match its arrays is a miss, never a render. Writes are atomic for readers:

* a local folder: temporary file, then ``os.replace`` (:mod:`fxval.files`), the record after the arrays,
  both under an exclusive lock of the entry's folder, so two processes writing one key leave one whole
  entry (the arrays and the record of one of them);
* S3: a conditional put (``If-None-Match: *``): the first writer's object stays, the second writer's put
  is refused by the server and counts as done once the entry it finds there verifies;
* any other fsspec store: the object is written under a temporary key and moved onto its name.

A remote store is read through a local folder (:class:`ReadThrough`, the local default cache folder): a
hit there costs no request, and every entry read from the remote store is kept there. When the store is
made it is probed: unreachable (or a bucket that does not exist) is one line naming the URL, before
anything renders; a store that denies writes is one line on stderr, and the run goes on with its entries
read (new renders are kept in the local folder only).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import secrets
import stat
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import xxhash

from fxval.errors import InputError
from fxval.files import atomic_write_bytes
from fxval.outdir import folder_lock, output_folder_around

ENTRY_SUFFIX = ".entry"
# The folders fxval keeps in a local cache folder: entries (renders/KK/) and render claims (claims/KK/).
CACHE_FOLDERS = ("renders", "claims")
# An entry file is read only when it is a regular file of at most this many bytes (a render of 4K with
# its extra outputs is a few hundred MB).
ENTRY_SIZE_LIMIT = 8 * 2**30


# Short timeouts and few retries: an unreachable store is reported in seconds, not after minutes of backoff.
S3_DEFAULTS = {"config_kwargs": {"connect_timeout": 5, "read_timeout": 60, "retries": {"max_attempts": 3}}}


@dataclass(frozen=True)
class Entry:
    """One verified entry: the arrays (``.npz`` bytes) and the render's info, filed under ``key``."""

    key: str
    data: bytes
    info: dict


def is_url(location) -> bool:
    """Whether ``location`` names an fsspec store (``PROTOCOL://...``) rather than a local folder."""
    return isinstance(location, str) and "://" in location


# The digest an entry's record holds of its arrays. XXH3-128: every entry a run reads is verified, and a
# warm run reads hundreds of megabytes (SHA-256 took about a second of it). It catches a damaged or
# half-written entry; the key, which names what the entry claims to be, stays SHA-256 (fxval.cache).
DIGEST = "xxh3_128"
_DIGESTS = {DIGEST: xxhash.xxh3_128_hexdigest,
            "sha256": lambda data: hashlib.sha256(data).hexdigest()}  # the records of earlier fxval versions


def digest(data: bytes) -> str:
    return _DIGESTS[DIGEST](data)


def record_of(key: str, data: bytes, info: dict) -> dict:
    return {"key": key, DIGEST: digest(data), "info": info}


def verified(key: str, record, data: bytes) -> Entry | None:
    """The entry when ``record`` is a JSON object of this ``key`` whose digest matches ``data``, else None."""
    # A record that is not ours (null, a list, another entry's record copied here) is a miss.
    if not isinstance(record, dict) or record.get("key") != key or not isinstance(record.get("info", {}), dict):
        return None
    kind = next((name for name in _DIGESTS if name in record), None)
    if kind is None or _DIGESTS[kind](data) != record[kind]:
        return None
    return Entry(key, data, record.get("info", {}))


def _notice(line: str) -> None:
    print(f"fxval: {line}", file=sys.stderr)


class LocalStore:
    """Entries in a local folder, today's layout (see the module docstring)."""

    writable = True

    def __init__(self, root: Path):
        self.root = Path(root)
        self.location = str(self.root)
        self._probe()

    def _probe(self) -> None:
        """Make the folder and write (and remove) a file in it, so that a cache that cannot be written is
        found now, with its name, rather than after the first render; and check that the folders fxval keeps
        in it are folders (a cache whose structure is not fxval's is refused, never written into)."""
        where = f"render cache folder {self.root}"
        holder = output_folder_around(self.root)
        if holder is not None:  # a later run replaces that folder whole, and would refuse the cache in it
            raise InputError(f"{where}: is inside {holder}, an output folder of fxval that a run replaces whole "
                             "(set --cache or FXVAL_CACHE_DIR to a folder outside it)")
        for p in [self.root, *self.root.parents]:
            if p.exists() or p.is_symlink():
                if not p.is_dir():
                    what = "is" if p == self.root else f"cannot be made: {p} is"
                    kind = "a file" if p.is_file() else "something else"
                    raise InputError(f"{where}: {what} {kind}, not a folder (set --cache or FXVAL_CACHE_DIR)")
                break
        try:
            self.root.mkdir(parents=True, exist_ok=True)
            fd, probe = tempfile.mkstemp(prefix=".fxval-probe-", dir=self.root)
            os.close(fd)
            os.unlink(probe)
        except OSError as err:
            reason = "is read-only" if err.errno in (13, 30) else f"cannot be written ({err.strerror or err})"
            if err.errno == 13 and not os.access(self.root, os.R_OK):
                reason = "cannot be read or written (permission denied)"
            raise InputError(f"{where}: {reason} (set --cache or FXVAL_CACHE_DIR to a writable folder)") from None
        if not os.access(self.root, os.R_OK | os.X_OK):
            raise InputError(f"{where}: cannot be read (set --cache or FXVAL_CACHE_DIR to a readable folder)")
        for name in CACHE_FOLDERS:
            check_cache_folder(self.root / name, self.root)

    def paths(self, key: str) -> tuple[Path, Path]:
        folder = self.root / "renders" / key[:2]
        return folder / f"{key}.npz", folder / f"{key}.json"

    def read(self, key: str) -> Entry | None:
        """The entry of ``key``, or None: missing, damaged (truncated, garbage, not a regular file, a folder
        where its file should be) or not this key's. A folder of the cache's own layout that is not a folder
        is an :class:`InputError` naming it."""
        data_path, meta_path = self.paths(key)
        check_cache_folder(data_path.parent, self.root)
        meta, data = entry_file(meta_path), entry_file(data_path)
        if meta is None or data is None:
            return None
        try:
            record = json.loads(meta)
        except (ValueError, RecursionError):
            return None
        return verified(key, record, data)

    def write(self, key: str, data: bytes, info: dict, *, replace: bool = True) -> None:
        data_path, meta_path = self.paths(key)
        check_cache_folder(data_path.parent, self.root)
        data_path.parent.mkdir(parents=True, exist_ok=True)
        # Without the lock, two writers could leave one's arrays beside the other's record (a permanent miss).
        with folder_lock(data_path.parent):
            blocked = [p for p in (data_path, meta_path) if not clear_entry_path(p)]
            if blocked:  # a folder of files fxval did not write: left as it is, and this render not kept
                _notice(f"render cache: {blocked[0]} is a folder that holds files, where an entry's file should "
                        "be; the render is not stored (remove the folder to cache it)")
                return
            atomic_write_bytes(data_path, data)
            atomic_write_bytes(meta_path, json.dumps(record_of(key, data, info), indent=1).encode())


def check_cache_folder(folder: Path, root: Path) -> None:
    """``folder`` (one of the cache's own, under ``root``) and every folder between it and ``root`` is a real
    folder or absent; anything else (a file, or a symbolic link, which would make fxval read and write
    entries somewhere outside the cache) is a cache whose structure is not fxval's: an :class:`InputError`
    naming it (fxval writes nothing over it, and never through it). ``root`` itself may be a link."""
    folder, root = Path(folder), Path(root)
    try:
        below = folder.relative_to(root).parts
    except ValueError:
        below = (folder.name,)
        root = folder.parent
    level = root
    for part in below:
        level = level / part
        try:
            mode = level.lstat().st_mode
        except FileNotFoundError:
            return
        except OSError as err:
            raise InputError(f"render cache folder {root}: {level} cannot be used ({err.strerror}); not a cache "
                             "of fxval (set --cache or FXVAL_CACHE_DIR to another folder)") from None
        if stat.S_ISLNK(mode):
            raise InputError(f"render cache folder {root}: {level} is a symbolic link, and fxval never reads or "
                             "writes its cache through a link (remove the link, or set --cache or FXVAL_CACHE_DIR "
                             "to another folder)")
        if not stat.S_ISDIR(mode):
            raise InputError(f"render cache folder {root}: {level} is not a folder, as fxval keeps it: not a "
                             "cache of fxval (set --cache or FXVAL_CACHE_DIR to another folder)")


def entry_file(path: Path) -> bytes | None:
    """The bytes of an entry's file, or None when it is missing or not a regular file of at most
    :data:`ENTRY_SIZE_LIMIT` bytes (opened without blocking: a FIFO or a device there is damage, a miss)."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    except OSError:
        return None
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode) or info.st_size > ENTRY_SIZE_LIMIT:
            return None
        with os.fdopen(os.dup(fd), "rb") as f:
            # Read what the file holds (a read of the limit itself would ask for the limit's memory up front),
            # and one byte more: a file that grew since fstat is being written by someone, a miss.
            data = f.read(info.st_size + 1)
        return data if len(data) == info.st_size else None
    except OSError:
        return None
    finally:
        os.close(fd)


def clear_entry_path(path: Path) -> bool:
    """Make ``path`` ready to be replaced by an entry's file: a file, a link or any other non-folder there is
    replaced by the rename itself (a link is replaced, never written through), and an empty folder is
    removed. False for a folder that holds anything, which is not fxval's to delete."""
    if path.is_symlink() or not path.is_dir():
        return True
    try:
        path.rmdir()
    except OSError:
        return False
    return True


def pack(key: str, data: bytes, info: dict) -> bytes:
    """One remote entry: the record as one JSON line, then the arrays."""
    return json.dumps(record_of(key, data, info), separators=(",", ":")).encode() + b"\n" + data


def unpack(key: str, blob: bytes) -> Entry | None:
    line, newline, data = blob.partition(b"\n")
    if not newline:
        return None
    try:
        record = json.loads(line)
    except (ValueError, RecursionError):
        return None
    return verified(key, record, data)


@dataclass
class RemoteStore:
    """Entries as single objects in an fsspec store (see the module docstring)."""

    location: str
    storage_options: dict = field(default_factory=dict)
    writable: bool = True
    notices: list = field(default_factory=list)  # what this store said on stderr (read-only, failed writes)

    def __post_init__(self):
        import fsspec

        protocol = self.location.split("://", 1)[0]
        configured = fsspec.config.conf.get(protocol, {})  # FSSPEC_S3_* variables, ~/.config/fsspec
        defaults = S3_DEFAULTS if protocol in ("s3", "s3a") and "config_kwargs" not in configured else {}
        options = {**defaults, **self.storage_options}
        try:
            self.fs, self.root = fsspec.core.url_to_fs(self.location.rstrip("/"), **options)
        except (ImportError, ValueError) as err:
            raise InputError(f"render cache {self.location}: cannot be opened ({_reason(err)})") from None
        self.conditional_put = "s3" in _protocols(self.fs)
        self._probe()

    def path(self, key: str) -> str:
        return f"{self.root}/renders/{key[:2]}/{key}{ENTRY_SUFFIX}"

    def _probe(self) -> None:
        """Read, then write and remove a probe object: unreachable is bad input; denied writes, read-only."""
        probe = f"{self.root}/.fxval-probe-{secrets.token_hex(8)}"
        try:
            self.fs.exists(probe)
        except PermissionError as err:  # reached, but these credentials may not read it
            raise InputError(f"render cache {self.location}: cannot be read ({_reason(err)})") from None
        except Exception as err:  # noqa: BLE001 - every client library has its own connection errors
            raise InputError(f"render cache {self.location}: cannot be reached ({_reason(err)})") from None
        try:
            self._put(probe, b"")
        except PermissionError as err:
            self.writable = False
            self._say(f"render cache {self.location} is read-only ({_reason(err)}): its entries are used, new "
                      "renders are not stored there")
            return
        except Exception as err:  # noqa: BLE001
            raise InputError(f"render cache {self.location}: cannot be written ({_reason(err)})") from None
        with contextlib.suppress(Exception):
            self.fs.rm_file(probe)

    def _say(self, line: str) -> None:
        self.notices.append(line)
        _notice(line)

    def _put(self, path: str, blob: bytes, *, replace: bool = False) -> None:
        if self.conditional_put:  # a PUT is atomic for readers on S3; the condition keeps the first entry
            self.fs.pipe_file(path, blob, **({} if replace else {"IfNoneMatch": "*"}))
            return
        parent = path.rsplit("/", 1)[0]
        tmp = f"{parent}/.tmp-{secrets.token_hex(8)}-{path.rsplit('/', 1)[1]}"
        with contextlib.suppress(Exception):  # object stores have no folders to make
            self.fs.makedirs(parent, exist_ok=True)
        self.fs.pipe_file(tmp, blob)
        try:
            self.fs.mv(tmp, path)
        finally:
            with contextlib.suppress(Exception):
                if self.fs.exists(tmp):
                    self.fs.rm_file(tmp)

    def read(self, key: str) -> Entry | None:
        try:
            blob = self.fs.cat_file(self.path(key))
        except FileNotFoundError:
            return None
        except Exception as err:  # noqa: BLE001 - a store that stopped answering costs a render, not the run
            self._say(f"render cache {self.location}: reading an entry failed ({_reason(err)}); rendering it")
            return None
        return unpack(key, blob)

    def write(self, key: str, data: bytes, info: dict, *, replace: bool = False) -> None:
        """Store an entry; ``replace`` (``--refresh``) replaces an entry that is already there."""
        if not self.writable:
            return
        try:
            self._put(self.path(key), pack(key, data, info), replace=replace)
        except Exception as err:  # noqa: BLE001
            # Another writer's conditional put won: its whole entry is there, and it is as good as ours.
            if self.read(key) is None:
                self._say(f"render cache {self.location}: storing an entry failed ({_reason(err)})")


class ReadThrough:
    """A remote store read through a local one: hits of the local folder cost no request, and what is read
    from the remote store is kept locally; writes go to both."""

    def __init__(self, remote: RemoteStore, local: LocalStore):
        self.remote, self.local = remote, local
        self.location = remote.location
        self.writable = remote.writable

    def read(self, key: str) -> Entry | None:
        hit = self.local.read(key)
        if hit is not None:
            return hit
        hit = self.remote.read(key)
        if hit is not None:
            self.local.write(key, hit.data, hit.info)
        return hit

    def write(self, key: str, data: bytes, info: dict, *, replace: bool = False) -> None:
        self.remote.write(key, data, info, replace=replace)
        self.local.write(key, data, info)


def open_store(location: str | Path, *, local: Path, storage_options: dict | None = None):
    """The store at ``location``: a :class:`LocalStore` for a folder, else a :class:`ReadThrough` of the
    fsspec store at that URL and the local folder ``local``."""
    if not is_url(location):
        return LocalStore(Path(location))
    remote = RemoteStore(str(location), dict(storage_options or {}))
    return ReadThrough(remote, LocalStore(local))


def _protocols(fs) -> tuple[str, ...]:
    protocol = fs.protocol
    return (protocol,) if isinstance(protocol, str) else tuple(protocol)


def _reason(err: BaseException) -> str:
    return " ".join(str(err).split()) or type(err).__name__
