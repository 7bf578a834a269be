"""Scene size limits: what one scene may hold, checked before anything renders.

A scene file downloaded from the internet may ask for any amount of work: 10,000 spotlights, a million
mesh entries, a texture per material. Each limit below has a default that fits every scene fxval is meant
for and an environment variable that raises (or lowers) it:

``FXVAL_MAX_LIGHTS`` (default 64)
    Spotlights in the scene. Each one is a shadow pass and a lighting pass in the realtime renderer and an
    emitter that every reference sample chooses among.
``FXVAL_MAX_TRIANGLES`` (default 4,000,000)
    Triangles of all meshes together. The triangles of the built-in shapes are counted from their keys
    when the scene is loaded, before a mesh is made; those of mesh files as each file is read, a glTF's
    from its accessors' counts for every mesh instance before any buffer is decoded (with at most three
    vertices per allowed triangle).
``FXVAL_MAX_TEXTURE_PIXELS`` (default 268,435,456: 256 textures of 1024x1024)
    Pixels of all textures together (scene materials', glTF and OBJ files' own; a material's copy of an
    image counts again), each image's declared size counted before it is decoded
    (:func:`fxval.imageio.pixel_allowance`). Each texture pixel takes 16 bytes of memory as linear float32
    RGB and alpha, so the default is about 4 GB: a Sponza-class scene (about a hundred materials over a few
    dozen 1024x1024 images) fits. While one image is made into a texture its stored samples (1 to 8 bytes a
    pixel) are held besides (:func:`fxval.scene.textures.texture_from_pixels`), never a float64 copy.

The resolution is limited on its own (:func:`fxval.case.check_resolution`), and each image read by the
pixel budget ``FXVAL_MAX_PIXELS`` (:func:`fxval.imageio.max_image_pixels`).
"""

from __future__ import annotations

import os
from dataclasses import dataclass

from fxval.errors import InputError

__all__ = ["Limit", "LIGHTS", "TRIANGLES", "TEXTURE_PIXELS", "LIMITS", "check_scene_entries",
           "procedural_triangles", "TriangleCount"]


@dataclass(frozen=True)
class Limit:
    """One documented limit: what it counts, its default and the environment variable that sets it."""

    what: str
    default: int
    variable: str

    def value(self) -> int:
        """The limit in force: the environment variable's value if it is set, else the default.

        Raises
        ------
        fxval.errors.InputError
            If the variable is set to anything but a positive whole number.
        """
        text = os.environ.get(self.variable)
        if text is None or not text.strip():
            return self.default
        try:
            value = int(text.strip().replace("_", ""))
        except ValueError:
            value = 0
        if value <= 0:
            raise InputError(f"{self.variable}={text!r}: expected a positive whole number of {self.what}")
        return value

    def check(self, count: int, where: str) -> None:
        """An InputError naming ``where`` if ``count`` exceeds the limit, with how to raise it."""
        limit = self.value()
        if count > limit:
            raise InputError(f"{where}: {count} {self.what}, more than the limit of {limit} "
                             f"(set {self.variable} to raise it)")


LIGHTS = Limit("lights", 64, "FXVAL_MAX_LIGHTS")
TRIANGLES = Limit("triangles", 4_000_000, "FXVAL_MAX_TRIANGLES")
TEXTURE_PIXELS = Limit("texture pixels", 16384 * 16384, "FXVAL_MAX_TEXTURE_PIXELS")
LIMITS = (LIGHTS, TRIANGLES, TEXTURE_PIXELS)


def procedural_triangles(spec) -> int:
    """The triangles a built-in shape entry makes (as :mod:`fxval.scene.geometry` makes them); 0 for a
    mesh file, whose triangles are counted as it is read."""
    shape = spec.shape
    if shape == "sphere":
        return 20 * 4 ** spec.subdivisions  # an icosphere: each subdivision splits a triangle in four
    if shape == "box":
        return 12
    if shape == "cylinder":
        return 4 * spec.sections  # two per side quad, one per cap slice at each end
    if shape == "plane":
        return 2
    if shape == "torus":
        return 2 * spec.major_sections * spec.minor_sections
    if shape == "tetrahedron":
        return 4
    if shape == "arch":
        return 8 * spec.sections  # four profile edges revolved, two triangles each per section
    return 0


def check_scene_entries(scene, source: str) -> None:
    """Refuse a scene whose entries alone exceed a limit: its lights, and the triangles its built-in shapes
    make (with those of its mesh files yet to be counted), before any mesh is made.

    Raises
    ------
    fxval.errors.InputError
        Naming ``source``, the count and the limit.
    """
    LIGHTS.check(len(scene.lights), f"{source}: key 'lights'")
    TRIANGLES.check(sum(procedural_triangles(spec) for spec in scene.meshes),
                    f"{source}: key 'meshes' (its built-in shapes)")


class TriangleCount:
    """The running count of a scene's triangles as its meshes are made, refused as soon as it exceeds the
    limit: memory stays within the limit and one mesh entry."""

    def __init__(self, source: str):
        self.source, self.total = source, 0

    def add(self, count: int, where: str) -> None:
        self.total += count
        TRIANGLES.check(self.total, f"{self.source}: the meshes up to {where} hold")
