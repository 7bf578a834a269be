"""What produced a render: the digest of exactly the code and data it depends on.

A cached render is reused only when nothing that produced it changed. What produced it is computed, not
listed by hand: the closure of fxval's own modules that the producing module imports (every ``import``
statement in it, at module level or inside functions, followed transitively), plus the shaders, TOML and
other data files that lie in the folders of the effect and reference packages in that closure (GLSL is
read from a module's own folder), plus any extra files a caller names (a user variant's own GLSL, which
may live outside fxval). Modules found only at run time (the effect registry's walk over ``realtime/``)
are not followed, so editing one effect never invalidates another effect's renders. The closure of what
renders stops at the modules that only measure (:data:`MEASURING_MODULES`), which effects import for their
figures: editing a metric measures every case again and renders none.
"""

from __future__ import annotations

import ast
import hashlib
import importlib.util
import sys
from functools import lru_cache
from pathlib import Path

ROOT_PACKAGE = "fxval"
# Folders whose data files (not only their Python) belong to what their modules produce.
DATA_PACKAGES = ("fxval.realtime.", "fxval.reference.")
DATA_SUFFIXES = {".glsl", ".frag", ".vert", ".comp", ".geom", ".toml", ".json", ".txt"}
NOT_PRODUCERS = {"thresholds.toml"}  # bounds judge a render; they never change one
# Modules that keep, carry or name renders and never compute one: the closure stops there, so a change to
# how renders are stored, sent to a farm or digested (this module) does not make every cached render stale.
STORAGE_MODULES = {"fxval.cache", "fxval.store", "fxval.farm", "fxval.derived", "fxval.provenance"}
# Modules that measure renders and never make one: the closure of what renders (a realtime frame's or a
# reference's key, :func:`render_digest`) stops there, so editing a metric re-measures every case and
# re-renders none. Effects import them for their figures, which are measured (their code digest names
# them). tests/test_provenance.py profiles every effect's renders and checks none calls them.
MEASURING_MODULES = frozenset({"fxval.compare"})


def _own(name: str) -> bool:
    return name == ROOT_PACKAGE or name.startswith(ROOT_PACKAGE + ".")


def _imported_names(path: Path, package: str) -> set[str]:
    """Every fxval module name an import statement anywhere in ``path`` may name."""
    return set(_parsed_imports(_content(path), str(path), package))


def _content(path: Path) -> bytes:
    """The bytes of ``path``, read again only when its status changed (a run digests the closures of every
    effect and reference many times, and they share most of their files; an edit, or a file put in its
    place, changes its modification time, size or inode)."""
    st = path.stat()
    return _read(str(path), (st.st_ino, st.st_size, st.st_mtime_ns, st.st_ctime_ns))


@lru_cache(maxsize=4096)
def _read(path: str, status: tuple) -> bytes:
    return Path(path).read_bytes()


@lru_cache(maxsize=4096)
def _parsed_imports(source: bytes, filename: str, package: str) -> frozenset[str]:
    """:func:`_imported_names` of ``source``, parsed once per content: a run digests the closures of
    every effect and reference, which share most of their modules, and parsing is what that costs."""
    tree = ast.parse(source, filename=filename)
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base_parts = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(base_parts + ([node.module] if node.module else []))
            else:
                base = node.module or ""
            names.add(base)
            names.update(f"{base}.{alias.name}" for alias in node.names)  # `from pkg import submodule`
    return frozenset(n for n in names if _own(n))


def _spec_of(name: str):
    """The module spec of ``name``, found as the import system would find it, without importing anything:
    importlib.util.find_spec imports a dotted name's parents, so that `from fxval.mitsuba_bsdf import X`
    (X a class) would load Mitsuba just to learn that X is not a module."""
    module = sys.modules.get(name)
    if module is not None and getattr(module, "__spec__", None) is not None:
        return module.__spec__
    parent, _, _ = name.rpartition(".")
    path = None
    if parent:
        parent_spec = _spec_of(parent)
        if parent_spec is None or parent_spec.submodule_search_locations is None:
            return None  # the parent is a module: `name` is something defined in it, not a module
        path = list(parent_spec.submodule_search_locations)
    for finder in sys.meta_path:
        find = getattr(finder, "find_spec", None)
        if find is None:
            continue
        try:
            spec = find(name, path)
        except (ImportError, ValueError, AttributeError):
            continue
        if spec is not None:
            return spec
    return None


@lru_cache(maxsize=None)
def module_closure(root: str, stop: frozenset = frozenset()) -> dict[str, Path]:
    """fxval's modules that ``root`` imports, transitively (``root`` and parent packages included), not
    following :data:`STORAGE_MODULES` nor ``stop``."""
    found: dict[str, Path] = {}
    stack = [root]
    while stack:
        name = stack.pop()
        if name in found or ((name in STORAGE_MODULES or name in stop) and name != root):
            continue
        spec = _spec_of(name)
        if spec is None or not spec.origin or not spec.origin.endswith(".py"):
            continue
        path = Path(spec.origin)
        found[name] = path
        package = name if spec.submodule_search_locations is not None else name.rpartition(".")[0]
        stack.extend(_imported_names(path, package))
        parts = name.split(".")
        stack.extend(".".join(parts[:i]) for i in range(1, len(parts)))  # importing a.b.c runs a and a.b
    return found


def declaring_module(value, attribute: str) -> str:
    """The name of the loaded fxval module whose ``attribute`` is ``value`` (the module that declares an
    ``EFFECT`` or a ``REFERENCE``), or a declaration of the same type and name: where the closure of what
    produces its renders starts."""
    modules = [(name, getattr(module, attribute, None)) for name, module in list(sys.modules.items()) if _own(name)]
    for name, declared in modules:
        if declared is value:
            return name
    for name, declared in modules:  # a copy of the declaration (an effect with a project's variants added)
        if type(declared) is type(value) and getattr(declared, "name", None) == getattr(value, "name", object()):
            return name
    raise LookupError(f"no loaded fxval module declares this {attribute} ({getattr(value, 'name', value)!r})")


def source_files(root: str, extra: tuple[Path, ...] = (), exclude: tuple[Path, ...] = (),
                 stop: frozenset = frozenset()) -> dict[str, Path]:
    """The files whose content produced what module ``root`` renders (see the module docstring).

    ``exclude`` names data files that are known not to take part (the GLSL of an effect's other variants,
    which lies in the same folder), so that editing one variant never re-renders another.

    Keyed by a label that is the same wherever fxval is installed: a module's dotted name, ``MODULE:FILE``
    for a data file in that module's folder, and ``extra:FILE`` for the files named in ``extra``.
    """
    modules = module_closure(root, stop)
    files = dict(modules)
    skip = {Path(p).resolve() for p in exclude} - {Path(p).resolve() for p in extra}
    for name, path in modules.items():
        if name.startswith(DATA_PACKAGES) and path.name == "__init__.py":  # a package: its folder's data
            for data in path.parent.iterdir():
                if (data.is_file() and data.suffix in DATA_SUFFIXES and data.name not in NOT_PRODUCERS
                        and data.resolve() not in skip):
                    files[f"{name}:{data.name}"] = data
    for data in extra:
        files[f"extra:{Path(data).name}"] = Path(data)
    return dict(sorted(files.items()))


def source_digest(root: str, extra: tuple[Path, ...] = (), exclude: tuple[Path, ...] = (),
                  stop: frozenset = frozenset()) -> str:
    """SHA-256 of the labels and contents of :func:`source_files`."""
    h = hashlib.sha256()
    for label, path in source_files(root, extra, exclude, stop).items():
        h.update(label.encode("utf-8", "surrogateescape") + b"\0")
        h.update(_content(path) + b"\0")
    return h.hexdigest()


def render_digest(root: str, extra: tuple[Path, ...] = (), exclude: tuple[Path, ...] = ()) -> str:
    """:func:`source_digest` of what renders: without the modules that only measure
    (:data:`MEASURING_MODULES`)."""
    return source_digest(root, extra, exclude, stop=MEASURING_MODULES)
