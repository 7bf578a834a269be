"""Finding declarations by name in a package's folders (effects in realtime/, ground truths in reference/)."""

from __future__ import annotations

import importlib
import pkgutil


def declarations(package, attribute: str, kind: type) -> list:
    """The ``attribute`` of every direct subpackage of ``package`` that defines one of type ``kind``."""
    found = []
    for info in pkgutil.iter_modules(package.__path__):
        module = importlib.import_module(f"{package.__name__}.{info.name}")
        value = getattr(module, attribute, None)
        if isinstance(value, kind):
            found.append(value)
    return found


def by_name(found: dict, kind: str, name: str):
    """``found[name]``, or an InputError naming the unknown ``kind`` and the known ones."""
    from fxval.errors import InputError

    if name not in found:
        raise InputError(f"unknown {kind} '{name}' (known: {', '.join(sorted(found))})")
    return found[name]
