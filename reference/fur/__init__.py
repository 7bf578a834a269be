"""Ground truth of fur: explicit strands grown from the strand field the realtime shells draw too
(:mod:`fxval.fur_strands`: the same roots, directions, lengths and colours), as Mitsuba ``linearcurve``
shapes with the strands' cross-section, on the same skin, under the same spotlight and ambient light (direct
lighting, path tracer of depth 2). As on the realtime side, the scene's fur-bearing mesh is drawn alone,
under the scene's first spotlight.

The strands are diffuse with their own colour by default (``strand_bsdf = "diffuse"``), so that differences
of shading model do not swamp those of geometry; ``strand_bsdf = "hair"`` uses Mitsuba's ``hair`` BSDF
(its default melanin concentrations) instead. Coverage does not depend on the choice. Outputs: ``color``, and ``coverage``, the fraction of each pixel's footprint
whose first hit is a strand. ``preset``: the fur mesh's own ("mesh"), or a preset's name.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np

from fxval.files import atomic_write_bytes
from fxval.mitsuba_env import mitsuba
from fxval.mitsuba_scene import material_bsdf, mesh_shape, register_bsdfs, light_dicts, sensor_dict
from fxval.references import ReferenceJob, ReferenceProduct


def _curve_files(strands, folder: Path) -> list[tuple[Path, np.ndarray]]:
    """One linearcurve file per strand colour: 'x y z radius' per control point, a blank line per curve."""
    files = []
    for g, colour in enumerate(strands.colours):
        pts = strands.points[strands.group == g]
        rows = np.concatenate([pts, np.full((*pts.shape[:2], 1), strands.radius)], axis=-1)
        text = "\n\n".join("\n".join(f"{x:.6f} {y:.6f} {z:.6f} {w:.6f}" for x, y, z, w in curve) for curve in rows)
        path = folder / f"strands_{hashlib.sha1(text.encode()).hexdigest()[:12]}.txt"
        if not path.exists():  # named by content and written atomically: an existing file is complete
            atomic_write_bytes(path, (text + "\n").encode())
        files.append((path, colour))
    return files


def fur_geometry(geometry, preset_name: str | None):
    """The scene's fur-bearing mesh (:class:`fxval.fur_strands.FurSkin`) and the strands grown on it with
    ``preset_name`` ("mesh" or None: the mesh's own preset) and the mesh's seed."""
    from fxval.fur_strands import fur_skin, grow, preset_of, skin_texels

    preset, seed = preset_of(geometry.scene, preset_name)
    skin = fur_skin(geometry)
    return skin, grow(preset, skin, skin_texels(geometry, skin.material), seed=seed)


def prepare(job: ReferenceJob):
    mi = mitsuba()
    register_bsdfs()
    if job.params["strand_bsdf"] not in ("diffuse", "hair"):
        from fxval.errors import InputError

        raise InputError(f"fur reference: strand_bsdf '{job.params['strand_bsdf']}' is not 'diffuse' or 'hair'")
    geometry = job.geometry
    from fxval.cache import default_cache_dir
    from fxval.fur_strands import fur_parts

    skin, strands = fur_geometry(geometry, job.params["preset"])
    parts = fur_parts(geometry)

    folder = default_cache_dir() / "strands"  # Mitsuba reads curves from files
    folder.mkdir(parents=True, exist_ok=True)
    files = _curve_files(strands, folder)

    def build(coverage: bool):
        d = {"type": "scene", "sensor": sensor_dict(geometry, job.resolution, seed=0)}
        if coverage:
            d["integrator"] = {"type": "aov", "aovs": "aa:albedo"}
        else:
            d["integrator"] = {"type": "path", "max_depth": 2}
            d["light_0"] = light_dicts(geometry)["light_0"]  # the first spotlight, as the shells' only light
            ambient = list(geometry.scene.ambient.radiance)
            if any(ambient):
                d["ambient"] = {"type": "constant", "radiance": {"type": "rgb", "value": ambient}}
        black = mi.load_dict({"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.0, 0.0, 0.0]}})
        for i, tri in enumerate(parts):
            d[f"mesh_{i}"] = mesh_shape(geometry, tri, black if coverage else material_bsdf(geometry, tri.material))
        for k, (path, colour) in enumerate(files):
            albedo = [1.0, 1.0, 1.0] if coverage else [float(c) for c in colour]
            bsdf = {"type": "diffuse", "reflectance": {"type": "rgb", "value": albedo}}
            if job.params["strand_bsdf"] == "hair" and not coverage:
                bsdf = {"type": "hair"}
            d[f"strands_{k}"] = {"type": "linearcurve", "filename": str(path), "bsdf": bsdf}
        return mi.load_dict(d)

    shaded, covered = build(False), build(True)

    def render_pass(seed: int, spp: int) -> dict[str, np.ndarray]:
        color = np.array(mi.render(shaded, spp=spp, seed=seed), dtype=np.float32)[..., :3]
        cov = np.array(mi.render(covered, spp=16, seed=seed), dtype=np.float32)[..., -3]  # 16: a square, for multijitter
        return {"color": color, "coverage": cov}

    return render_pass


REFERENCE = ReferenceProduct(
    name="fur",
    summary="explicit strands (Mitsuba linearcurve) grown from the shells' strand field, direct light",
    prepare=prepare,
    outputs=("color", "coverage"),
    defaults={"preset": "mesh", "strand_bsdf": "diffuse"},
    spp={"draft": 64, "final": 256},
    pass_spp=64,  # multijitter wants a square sample count per pass
    convention=("an approximation: fxval's own strand model (strands grown from the shells' strand field), "
                "diffuse curves by default, direct light only: the shells are measured against it, not against "
                "measured hair"),
)
