"""The one scene description both renderers consume.

Units: metres for lengths, degrees for angles, linear Rec.709 RGB for colours. Lights follow Mitsuba's
``spot`` emitter exactly: radiant intensity ``intensity`` in W/sr, full intensity inside ``beam_width``,
falling linearly *in angle* to zero at ``cutoff_angle``, and inverse-square distance falloff. The ambient
term is a constant radiance from every direction.

A scene's materials are Lambert plus a normalised Blinn-Phong lobe (:class:`Material`)::

    f(wi, wo) = albedo / pi + specular * (exponent + 8) / (8 pi) * max(0, n.h)^exponent

and a glTF file's are glTF 2.0's metallic-roughness model (:class:`MetallicRoughness`, the BRDF of the
specification's Appendix B); both renderers evaluate each (the realtime shader in GLSL, the reference as a
Mitsuba BSDF plugin), and neither is ever turned into the other.

Every model forbids unknown keys, so a misspelt key fails loudly (pbrt-v4's rule). Numbers are strict: a
bool is not a number (pydantic would take ``radius = true`` as 1.0), every float must be finite in float32,
the precision both renderers compute in (``1e39`` is finite in float64 but infinite there), and a value
that must be positive must stay positive in float32 (a near clip of ``1e-46`` would become 0).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Literal, Union

from pydantic import (AfterValidator, BaseModel, BeforeValidator, ConfigDict, Discriminator, Field, Tag,
                      TypeAdapter, model_validator)

FLOAT32_MAX = 3.4028234663852886e38  # numpy.finfo(numpy.float32).max
FLOAT32_TINY = 1.1754943508222875e-38  # the smallest normal float32 (GPUs may flush subnormals to zero)


def _not_bool(value):
    """TOML's true/false are not numbers (pydantic's lax mode would take them as 1 and 0)."""
    if isinstance(value, bool):
        raise ValueError(f"expected a number, got {str(value).lower()}")
    return value


def _fits_float32(value: float) -> float:
    if math.isfinite(value) and abs(value) > FLOAT32_MAX:
        raise ValueError(f"{value!r} is infinite in float32, the renderers' precision (at most {FLOAT32_MAX:.6g})")
    return value


def _positive_in_float32(value: float) -> float:
    if 0.0 < value < FLOAT32_TINY:
        raise ValueError(f"{value!r} is 0 in float32, the renderers' precision (at least {FLOAT32_TINY:.6g})")
    return value


Float = Annotated[float, BeforeValidator(_not_bool), AfterValidator(_fits_float32)]
Int = Annotated[int, BeforeValidator(_not_bool)]
Pos = Annotated[Float, Field(gt=0.0), AfterValidator(_positive_in_float32)]

Vec3 = tuple[Float, Float, Float]
Colour = Annotated[tuple[Float, Float, Float], Field(description="linear RGB")]
NonNegColour = tuple[
    Annotated[Float, Field(ge=0.0)], Annotated[Float, Field(ge=0.0)], Annotated[Float, Field(ge=0.0)]
]
UnitColour = tuple[
    Annotated[Float, Field(ge=0.0, le=1.0)],
    Annotated[Float, Field(ge=0.0, le=1.0)],
    Annotated[Float, Field(ge=0.0, le=1.0)],
]


class Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class Camera(Strict):
    position: Vec3
    target: Vec3
    up: Vec3 = (0.0, 1.0, 0.0)
    fov: Annotated[Pos, Field(lt=180.0, description="field of view in degrees")] = 45.0
    fov_axis: Literal["x", "y"] = "x"
    near: Pos = 0.05
    far: Pos = 100.0
    aperture_radius: Annotated[Float, Field(ge=0.0, description="thin-lens aperture radius, metres")] = 0.0
    focus_distance: Annotated[Pos, Field(description="distance of the focal plane, metres")] = 5.0

    @model_validator(mode="after")
    def _check(self) -> "Camera":
        if self.far <= self.near:
            raise ValueError(f"far ({self.far}) must be greater than near ({self.near})")
        d = [t - p for t, p in zip(self.target, self.position)]
        if math.sqrt(sum(x * x for x in d)) < 1e-9:
            raise ValueError("target equals position: the camera has no view direction")
        cross = (
            d[1] * self.up[2] - d[2] * self.up[1],
            d[2] * self.up[0] - d[0] * self.up[2],
            d[0] * self.up[1] - d[1] * self.up[0],
        )
        if math.sqrt(sum(x * x for x in cross)) < 1e-9:
            raise ValueError("up is parallel to the view direction")
        return self


class Spotlight(Strict):
    name: str
    position: Vec3
    target: Vec3
    intensity: NonNegColour = Field(description="radiant intensity, W/sr")
    cutoff_angle: Annotated[Pos, Field(le=90.0, description="degrees")] = 30.0
    beam_width: Annotated[Pos, Field(le=90.0, description="degrees")] = 20.0

    @model_validator(mode="after")
    def _check(self) -> "Spotlight":
        if self.beam_width > self.cutoff_angle:
            raise ValueError(f"beam_width ({self.beam_width}) exceeds cutoff_angle ({self.cutoff_angle})")
        if math.dist(self.target, self.position) < 1e-9:
            raise ValueError("target equals position: the spotlight has no direction")
        return self


class Ambient(Strict):
    radiance: NonNegColour = (0.0, 0.0, 0.0)


class Material(Strict):
    albedo: UnitColour | None = None
    albedo_texture: str | None = Field(
        default=None,
        description="an sRGB image file (relative to the scene file) or 'builtin:NAME'",
    )
    albedo_factor: Annotated[UnitColour, Field(description="multiplies the texture (glTF's baseColorFactor)")] = (
        1.0, 1.0, 1.0)
    texture_scale: Pos = 1.0
    wrap: Literal["repeat", "clamp", "mirror"] = Field(default="repeat", description="the texture's wrap mode")
    specular: UnitColour = (0.0, 0.0, 0.0)
    exponent: Annotated[Float, Field(ge=1.0, le=10000.0)] = 32.0
    alpha_cutoff: Annotated[Float, Field(gt=0.0, le=1.0)] | None = Field(
        default=None, description="alpha test: the surface exists where the texture's alpha >= this")

    @model_validator(mode="after")
    def _check(self) -> "Material":
        if (self.albedo is None) == (self.albedo_texture is None):
            raise ValueError("give exactly one of albedo or albedo_texture")
        if self.alpha_cutoff is not None and self.albedo_texture is None:
            raise ValueError("alpha_cutoff needs an albedo_texture (its alpha channel is tested)")
        return self


class TextureSlot(Strict):
    """One texture of a metallic-roughness material: its image and how its texture coordinates are read.

    ``offset``, ``rotation`` and ``scale`` are glTF's ``KHR_texture_transform``: the texture is sampled at
    ``T(offset) R(rotation) S(scale) (u, v, 1)``, with the extension's rotation matrix (see :meth:`uv_matrix`).
    """

    image: str = Field(description="the image: a file's own image ('FILE#images[N]') or a file next to the scene")
    wrap: Literal["repeat", "clamp"] = "repeat"
    offset: tuple[Float, Float] = (0.0, 0.0)
    rotation: Float = Field(default=0.0, description="radians")
    scale: tuple[Float, Float] = (1.0, 1.0)

    def uv_matrix(self) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        """The first two rows of the 3x3 matrix that maps (u, v, 1) to where the texture is sampled."""
        c, s = math.cos(self.rotation), math.sin(self.rotation)
        (sx, sy), (tx, ty) = self.scale, self.offset
        # T R S, with KHR_texture_transform's R = mat3(c, -s, 0, s, c, 0, 0, 0, 1) (GLSL's columns).
        return (c * sx, s * sy, tx), (-s * sx, c * sy, ty)

    @property
    def transformed(self) -> bool:
        return self.offset != (0.0, 0.0) or self.rotation != 0.0 or self.scale != (1.0, 1.0)


MIN_ROUGHNESS = 0.045  # below it a GGX lobe under a point light is narrower than a pixel: both sides clamp


class MetallicRoughness(Strict):
    """glTF 2.0's metallic-roughness material, with the specification's defaults for every absent value.

    Per texel: base colour = ``base_color`` x ``base_color_texture`` (sRGB), metallic = ``metallic`` x the
    ``metallic_roughness_texture``'s blue channel, roughness = ``roughness`` x its green channel (linear),
    clamped below at :data:`MIN_ROUGHNESS`. The BRDF (Appendix B of the specification)::

        c_diff = base (1 - metallic),  f0 = 0.04 (1 - metallic) + base metallic,  a = roughness^2
        F = f0 + (1 - f0) (1 - |v.h|)^5
        f = (1 - F) c_diff / pi + F D V
        D = a^2 / (pi ((n.h)^2 (a^2 - 1) + 1)^2)
        V = 0.5 / (n.l sqrt((n.v)^2 (1 - a^2) + a^2) + n.v sqrt((n.l)^2 (1 - a^2) + a^2))

    (V is the height-correlated Smith term of GGX). ``normal_texture`` perturbs the shading normal in the
    tangent frame of the mesh (``n = normalize(t x + b y + n z)``, x and y scaled by ``normal_scale``, b =
    sign x n x t); ``occlusion_texture``'s red channel darkens the ambient term only (by
    ``1 + occlusion_strength (occlusion - 1)``); ``emissive`` x ``emissive_texture`` is radiance the surface
    emits (glTF's emissive factor times ``KHR_materials_emissive_strength``). Two-sided, as every fxval
    material: a face seen from behind is shaded with its normal turned towards the viewer.

    ``alpha_mode``: OPAQUE; MASK, the alpha test (the surface exists where the base colour's alpha >=
    ``alpha_cutoff``); BLEND, transparency: the surface is composited "over" what lies behind it with
    coverage alpha = the base colour's alpha (``base_alpha`` x the texture's alpha, linear), pixel = alpha x
    (its own shading: every light, ambient, emission) + (1 - alpha) x (what lies behind). A BLEND surface
    casts no shadow and occludes no AO ray, on both sides, and is not in the realtime G-buffer (SSAO, the
    interior mask and the G-buffer product see what is behind it). The reference is exact (stochastic
    transparency at the camera ray); the realtime side sorts BLEND meshes back to front per object (by the
    distance of each mesh's bounding-box centre from the camera) and, within a mesh, composites the
    triangles that face the camera over those that face away (exact for a convex closed mesh), never
    sorting further: where two BLEND meshes interleave in depth, or a non-convex mesh overlaps itself on
    screen with layers facing the same way, it may composite them in the wrong order.
    """

    model: Literal["metallic_roughness"]
    base_color: UnitColour = (1.0, 1.0, 1.0)
    base_alpha: Annotated[Float, Field(ge=0.0, le=1.0)] = 1.0
    base_color_texture: TextureSlot | None = None
    metallic: Annotated[Float, Field(ge=0.0, le=1.0)] = 1.0
    roughness: Annotated[Float, Field(ge=0.0, le=1.0)] = 1.0
    metallic_roughness_texture: TextureSlot | None = None
    normal_texture: TextureSlot | None = None
    normal_scale: Float = 1.0
    occlusion_texture: TextureSlot | None = None
    occlusion_strength: Annotated[Float, Field(ge=0.0, le=1.0)] = 1.0
    emissive: NonNegColour = (0.0, 0.0, 0.0)
    emissive_texture: TextureSlot | None = None
    alpha_mode: Literal["OPAQUE", "MASK", "BLEND"] = "OPAQUE"
    alpha_cutoff: Annotated[Float, Field(gt=0.0, le=1.0)] | None = Field(
        default=None, description="MASK: the surface exists where alpha >= this (BLEND has none: alpha is coverage)")
    texture_scale: Pos = 1.0  # a scene material's; always 1 for a glTF's (KHR_texture_transform scales there)

    @model_validator(mode="after")
    def _check(self) -> "MetallicRoughness":
        if self.alpha_mode == "BLEND" and self.alpha_cutoff is not None:
            raise ValueError("alpha_cutoff is MASK's alpha test: a BLEND material's alpha is its coverage")
        return self

    @property
    def blends(self) -> bool:
        """Whether the material is composited over what lies behind it (``alpha_mode`` BLEND)."""
        return self.alpha_mode == "BLEND"

    def slots(self) -> dict[str, TextureSlot]:
        """The textures the material has, by slot name (:data:`TEXTURE_SLOTS`)."""
        return {slot: getattr(self, f"{slot}_texture") for slot in TEXTURE_SLOTS
                if getattr(self, f"{slot}_texture") is not None}

    @property
    def emits(self) -> bool:
        return any(self.emissive)


TEXTURE_SLOTS = ("base_color", "metallic_roughness", "normal", "occlusion", "emissive")


def slot_key(material: str, slot: str) -> str:
    """The key of a material's texture in a baked scene's textures: the base colour's is the material's own
    name (what the alpha test, fur and the albedo-reading passes look up), the others ``MATERIAL#SLOT``."""
    return material if slot == "base_color" else f"{material}#{slot}"


def _material_kind(value) -> str:
    """A material with a ``model`` key is checked as the one model that has it (so a misspelt model is
    named as such); one without is Blinn-Phong."""
    has_model = "model" in value if isinstance(value, dict) else hasattr(value, "model")
    return "metallic_roughness" if has_model else "blinn_phong"


AnyMaterial = Annotated[Union[Annotated[Material, Tag("blinn_phong")],
                              Annotated[MetallicRoughness, Tag("metallic_roughness")]],
                        Discriminator(_material_kind)]
MATERIAL_ADAPTER = TypeAdapter(AnyMaterial)


def is_metallic_roughness(material) -> bool:
    return isinstance(material, MetallicRoughness)


def _uniform_scale(value):
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return (value, value, value)
    return value


class Transform(Strict):
    translate: Vec3 = (0.0, 0.0, 0.0)
    rotate: Vec3 = Field(default=(0.0, 0.0, 0.0), description="Euler angles in degrees, applied X, then Y, then Z")
    # One factor or three; one is taken as three equal ones (a union would name pydantic's members in errors).
    scale: Annotated[tuple[Pos, Pos, Pos], BeforeValidator(_uniform_scale)] = (1.0, 1.0, 1.0)


Segments = Annotated[Int, Field(ge=3, le=1024)]


FUR_PRESETS = ("long_uncombed", "short_combed")  # fxval.fur_strands.PRESETS (checked there)


def _fur_table(value):
    """``fur = "PRESET"`` is short for ``fur = {preset = "PRESET"}``."""
    return {"preset": value} if isinstance(value, str) else value


class Fur(Strict):
    """Fur grown on a mesh: its strands' roots are drawn area-uniformly over the mesh's triangles with the
    random ``seed`` (:mod:`fxval.fur_strands`), the same strands on both sides."""

    preset: Literal[FUR_PRESETS]  # type: ignore[valid-type]
    seed: Annotated[Int, Field(ge=0, lt=2**32, description="seed of the strands' roots")] = 0


class _MeshBase(Strict):
    name: str
    material: str
    transform: Transform = Transform()
    fur: Annotated[Fur, BeforeValidator(_fur_table)] | None = Field(
        default=None, description="grow fur on the mesh (the fur effect's surface): a preset name, or a table "
                                  "{preset = NAME, seed = N}")


class SphereMesh(_MeshBase):
    shape: Literal["sphere"]
    radius: Pos = 1.0
    subdivisions: Annotated[Int, Field(ge=1, le=7)] = 4


class BoxMesh(_MeshBase):
    shape: Literal["box"]
    size: tuple[Pos, Pos, Pos] = (1.0, 1.0, 1.0)


class CylinderMesh(_MeshBase):
    shape: Literal["cylinder"]
    radius: Pos = 0.5
    height: Pos = 1.0
    sections: Segments = 48


class PlaneMesh(_MeshBase):
    shape: Literal["plane"]
    size: tuple[Pos, Pos] = (1.0, 1.0)


class TorusMesh(_MeshBase):
    shape: Literal["torus"]
    major_radius: Pos = 1.0
    minor_radius: Pos = 0.3
    major_sections: Segments = 96
    minor_sections: Segments = 48


class TetrahedronMesh(_MeshBase):
    """A regular tetrahedron of edge ``size`` centred on the origin, one vertex up (+Y): sharp edges for fur
    (the seed paper's failure case, "tetras or even cubes")."""

    shape: Literal["tetrahedron"]
    size: Pos = 1.0


class ArchMesh(_MeshBase):
    """A half ring (an arch) in the XY plane, springing from y = 0, extruded along Z by ``depth``."""

    shape: Literal["arch"]
    inner_radius: Pos = 1.0
    outer_radius: Pos = 1.3
    depth: Pos = 0.5
    sections: Segments = 32

    @model_validator(mode="after")
    def _check(self) -> "ArchMesh":
        if self.outer_radius <= self.inner_radius:
            raise ValueError("outer_radius must exceed inner_radius")
        return self


class FileMesh(_MeshBase):
    """A mesh file. glTF (.gltf, .glb) and OBJ with MTL bring their own materials, one per primitive, unless
    ``material`` names one scene material for all of it; ``materials`` replaces the file's materials by name
    with scene materials."""

    shape: Literal["file"]
    file: str = Field(description="OBJ, PLY or glTF file, relative to the scene file")
    material: str | None = None  # type: ignore[assignment]
    materials: dict[str, str] = Field(default_factory=dict,
                                      description="the file's material name -> a scene material that replaces it")


MeshSpec = Annotated[
    Union[SphereMesh, BoxMesh, CylinderMesh, PlaneMesh, TorusMesh, TetrahedronMesh, ArchMesh, FileMesh],
    Field(discriminator="shape"),
]


class Scene(Strict):
    name: str
    description: str = ""
    camera: Camera
    ambient: Ambient = Ambient()
    lights: list[Spotlight] = Field(default_factory=list)
    materials: dict[str, AnyMaterial] = Field(default_factory=dict)  # none needed where files bring their own
    meshes: Annotated[list[MeshSpec], Field(min_length=1)]
    # Folder that relative file names (meshes, textures) are resolved against; not part of the TOML.
    base_dir: Path | None = Field(default=None, exclude=True)

    @model_validator(mode="after")
    def _check(self) -> "Scene":
        known = ", ".join(sorted(self.materials))
        for i, mesh in enumerate(self.meshes):
            wanted = [mesh.material] + list(getattr(mesh, "materials", {}).values())
            for name in wanted:
                if name is not None and name not in self.materials:
                    raise ValueError(f"meshes[{i}] ('{mesh.name}'): unknown material '{name}' (known: {known})")
        for kind, names in (("mesh", [m.name for m in self.meshes]), ("light", [l.name for l in self.lights])):
            dupes = sorted({n for n in names if names.count(n) > 1})
            if dupes:
                raise ValueError(f"duplicate {kind} name(s): {', '.join(dupes)}")
        return self

    def resolve(self, relative: str) -> Path:
        """Resolve a file name of the scene (mesh, texture) against the scene file's folder."""
        p = Path(relative)
        if not p.is_absolute() and self.base_dir is not None:
            p = self.base_dir / p
        return p
