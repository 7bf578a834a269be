"""``fxval scene SCENE``: what a scene holds and how it is lit, and a quick realtime preview, so that a user
can place lights and camera before a full run (which renders references)."""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from fxval.compare_cli import exposure_stops
from fxval.scene.model import is_metallic_roughness


def add_parser(sub) -> None:
    p = sub.add_parser("scene", help="describe a scene (bounds, meshes, materials, textures, lights, effects) "
                       "and write a realtime preview")
    p.add_argument("scene", help="embedded scene name or a scene .toml")
    p.add_argument("--preview", default="scene-preview.png", help="preview PNG path (default scene-preview.png): "
                   "a new file, or a preview fxval wrote (fxval.outdir)")
    p.add_argument("--res", default="640x360", help="preview resolution WxH (default 640x360)")
    p.add_argument("--exposure", metavar="STOPS", type=exposure_stops, default=0.0,
                   help="preview exposure in stops (default 0)")


def light_coverage(gbuffer: dict, light) -> float:
    """The fraction of the view's pixels that see a surface inside ``light``'s cone and facing it (its
    shadows are not counted: the preview shows them)."""
    covered = gbuffer["ids"] > 0
    if not covered.any():
        return 0.0
    p, n = gbuffer["position"], gbuffer["normal"]
    to_light = np.asarray(light.position, dtype=np.float64) - p
    dist = np.linalg.norm(to_light, axis=-1, keepdims=True)
    l = to_light / np.maximum(dist, 1e-30)
    axis = np.subtract(light.target, light.position)
    axis = axis / np.linalg.norm(axis)
    in_cone = np.sum(-l * axis, axis=-1) > math.cos(math.radians(light.cutoff_angle))
    facing = np.sum(n * l, axis=-1) > 0
    return float(np.count_nonzero(in_cone & facing & covered)) / covered.size


def describe(geometry) -> list[str]:
    """Lines on the scene's geometry: bounds, meshes, triangles, materials and textures."""
    scene = geometry.scene
    lo, hi = geometry.bounds
    tris = sum(len(m.indices) for m in geometry.meshes)
    used = sorted({m.material for m in geometry.meshes})
    lines = [f"scene: {scene.name}" + (f" ({scene.description})" if scene.description else ""),
             f"bounds: min {_vec(lo)} max {_vec(hi)} (size {_vec(hi - lo)} m)",
             f"meshes: {len(scene.meshes)} entries, {len(geometry.meshes)} primitives, {tris} triangles",
             f"materials: {len(used)} used"]
    for name in used:
        mat = geometry.material(name)
        alpha = f", alpha test >= {mat.alpha_cutoff:g}" if mat.alpha_cutoff is not None else ""
        if is_metallic_roughness(mat):
            lines.append(f"  {name}: {metallic_roughness_summary(mat)}{alpha}")
            continue
        kind = "texture" if name in geometry.textures else f"albedo {_vec(mat.albedo)}"
        lines.append(f"  {name}: Blinn-Phong, {kind}, specular {_vec(mat.specular)}, exponent {mat.exponent:.4g}{alpha}")
    if geometry.notes:
        lines.append(f"not used by fxval: {len(geometry.notes)} kind{'s' if len(geometry.notes) > 1 else ''}")
        lines += [f"  {note.line.removeprefix('fxval: warning: ')}" for note in geometry.notes]
    lines.append(f"textures: {len(geometry.textures)}")
    for name, tex in sorted(geometry.textures.items()):
        h, w = tex.shape
        lines.append(f"  {name}: {w}x{h}, {tex.wrap}" + (", with alpha" if tex.has_alpha else ""))
    return lines


def metallic_roughness_summary(mat) -> str:
    """One line on a metallic-roughness material: each value as a factor and the texture it multiplies."""
    def factor(value: str, slot: str) -> str:
        return f"{value} x texture" if getattr(mat, f"{slot}_texture") is not None else value

    parts = [f"base colour {factor(_vec(mat.base_color), 'base_color')}",
             f"metallic {factor(f'{mat.metallic:.3g}', 'metallic_roughness')}",
             f"roughness {factor(f'{mat.roughness:.3g}', 'metallic_roughness')}"]
    if mat.normal_texture is not None:
        parts.append(f"normal map (scale {mat.normal_scale:.3g})")
    if mat.occlusion_texture is not None:
        parts.append(f"occlusion map (strength {mat.occlusion_strength:.3g})")
    if mat.emits:
        parts.append(f"emissive {factor(_vec(mat.emissive), 'emissive')}")
    if mat.alpha_mode != "OPAQUE":
        parts.append(f"alpha {mat.alpha_mode}")
    transformed = [slot for slot, spec in mat.slots().items() if spec.transformed]
    if transformed:
        parts.append(f"texture transform on {', '.join(transformed)}")
    return "metallic-roughness, " + ", ".join(parts)


def _vec(v) -> str:
    return "(" + ", ".join(f"{x:.3g}" for x in v) + ")"


PREVIEW_KIND = "scene-preview"  # the PNG mark of a preview (fxval.outdir.png_mark)


def preview_rule(scene_arg: str) -> dict:
    """How ``--preview`` is checked (:func:`fxval.outdir.check_output_file`): a new path, or a preview PNG
    fxval wrote; never the scene file itself."""
    from fxval.outdir import png_written_by_fxval

    scene_file = Path(scene_arg)
    return {"option": "--preview", "what": "preview PNG",
            "written_by_fxval": lambda path: png_written_by_fxval(path, PREVIEW_KIND),
            "inputs": [scene_file] if scene_file.exists() else []}


def preview(geometry, resolution: tuple[int, int], path: Path, exposure: float,
            rule: dict | None = None) -> tuple[dict, float]:
    """The realtime lit frame (Blinn-Phong, PCF shadows, ambient) at one sample per pixel, as a PNG
    marked as fxval's preview; ``rule`` (:func:`preview_rule`) is checked again just before writing.
    Returns the G-buffer of the view and the seconds it took."""
    from fxval.compare import tonemap
    from fxval.gl import session
    from fxval.imageio import write_png
    from fxval.outdir import check_output_file, png_mark
    from fxval.realtime.deferred import LIT_LIGHTING, renderer_for

    start = time.perf_counter()
    gpu = session()
    r = renderer_for(gpu, geometry, resolution, supersample=1, shadow_map_size=1024)
    image, _ = r.render(gpu.program(LIT_LIGHTING), LIT_LIGHTING.bound_params, frames=(0, 1), ambient=True,
                        frame=LIT_LIGHTING)
    if rule is not None:
        path = check_output_file(path, **rule)
    write_png(path, tonemap(image, exposure=exposure), pnginfo=png_mark(PREVIEW_KIND))
    return r.gbuffer(), time.perf_counter() - start


def cmd_scene(args) -> int:
    from fxval.applies import skipped_effects
    from fxval.case import parse_resolution
    from fxval.effects import effects
    from fxval.scene import load_scene
    from fxval.cache import RenderCache
    from fxval.outdir import check_output_file
    from fxval.scene.baked import keep_baked
    from fxval.scene.geometry import build_geometry

    rule = preview_rule(args.scene)
    path = check_output_file(Path(args.preview), **rule)  # before the scene is loaded or anything renders
    scene = load_scene(args.scene)
    resolution = parse_resolution(args.res)
    cache = RenderCache()
    geometry = build_geometry(scene, cache=cache)  # baked once: `fxval run` of the scene loads it, and back
    keep_baked(cache, [geometry])
    for line in describe(geometry):
        print(line)
    rule["inputs"] = [*rule["inputs"], *(geometry.read_files or ())]  # its meshes and textures: inputs too
    check_output_file(path, **rule)  # now that they are known, and still before the preview renders
    g, seconds = preview(geometry, resolution, path, args.exposure, rule)
    print(f"lights: {len(scene.lights)}")
    for light in scene.lights:
        print(f"  {light.name}: lights {100 * light_coverage(g, light):.1f}% of the view "
              f"(in its cone and facing it; shadows not counted)")
    skipped = skipped_effects(scene)
    print("effects that apply: " + (", ".join(n for n in sorted(effects()) if n not in skipped) or "none"))
    for name, why in skipped.items():
        print(f"  skipped: {name} ({why})")
    print(f"preview: {path.resolve()} ({resolution[0]}x{resolution[1]}, realtime, {seconds:.1f} s)")
    return 0
