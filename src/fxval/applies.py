"""Which effects apply to a scene: each effect declares what it needs (``Effect.needs``), and a run on a
user's scene plans only the effects whose needs it meets, listing the others with the reason."""

from __future__ import annotations

from fxval.effects import effect, effects
from fxval.errors import InputError


def skipped_effects(scene, names: list[str] | None = None) -> dict[str, str]:
    """effect name -> why it does not apply to ``scene`` (a Scene), for ``names`` (default: all effects)."""
    out = {}
    for name in names or sorted(effects()):
        why = effect(name).skip_reason(scene)
        if why is not None:
            out[name] = why
    return out


def applicable_effects(scene_name: str | None, names: list[str] | None) -> list[str]:
    """The effects a run plans: all of ``names`` (default: every effect) on their default scenes; on
    ``scene_name``, those that apply to it. An effect named explicitly that does not apply is an error."""
    chosen = list(names or sorted(effects()))
    if scene_name is None:
        return chosen
    from fxval.scene import load_scene

    skipped = skipped_effects(load_scene(scene_name), chosen)
    if names:
        for name in names:
            if name in skipped:
                raise InputError(f"effect '{name}' does not apply to scene '{scene_name}': {skipped[name]}")
    return [n for n in chosen if n not in skipped]
