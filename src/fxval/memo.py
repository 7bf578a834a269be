"""Facts about arrays that cannot change, worked out once while the array lives (digests, finiteness,
a tonemapped copy): by the array's id, checked with a weak reference. Imports nothing of fxval, so a
module that uses it (fxval.compare) keeps its code digest (fxval.provenance) to itself."""

from __future__ import annotations

import weakref
from collections.abc import Callable

import numpy as np

__all__ = ["frozen", "remembered"]

# What was worked out about arrays nobody can change, by id while they live (see remembered).
_FACTS: dict[int, tuple[weakref.ref, dict]] = {}


def remembered(array: np.ndarray, what, compute: Callable[[np.ndarray], object]):
    """``compute(array)``, worked out once per ``what`` for an array that cannot change (read-only and
    owning its data: a derived value's arrays, a grey reference made RGB; see :func:`frozen`) and
    remembered while the array lives; computed every time for any other. Renders stay writable: Mitsuba's
    Bitmap and flip-evaluator's HDR mode refuse read-only arrays."""
    if not isinstance(array, np.ndarray) or array.flags.writeable or not array.flags.owndata:
        return compute(array)
    key = id(array)
    entry = _FACTS.get(key)
    if entry is None or entry[0]() is not array:
        def forget(ref, key=key, facts=_FACTS) -> None:  # the dict itself: module globals go at exit
            if facts.get(key, (None,))[0] is ref:
                del facts[key]

        entry = _FACTS[key] = (weakref.ref(array, forget), {})
    facts = entry[1]
    if what not in facts:
        facts[what] = compute(array)
    return facts[what]


def frozen(array: np.ndarray) -> np.ndarray:
    """``array``, made read-only (an array this process made and will not change again)."""
    array.flags.writeable = False
    return array
