"""The cost of glTF's metallic-roughness materials against Blinn-Phong, on the same generated geometry.

For each of two generated scenes (fxval.scenegen, seed 21 at 1 m: the same triangles, lights and camera,
once with Blinn-Phong materials and once with metallic-roughness ones with textured metallic, roughness
and normal maps), at 640x360:

1. the bake (fxval.scene.geometry: slot textures, tangents) in seconds and its tracemalloc peak;
2. the realtime shading frame's pass times (G-buffer, lighting), median of 5 after 2 warm-up frames;
3. the reference (Mitsuba direct light, 64 spp, one pass) in seconds.

Prints the table and the process's peak resident memory, and writes it to docs/performance.md (its own
section). Target: metallic-roughness costs at most 2x Blinn-Phong in each step.

    .venv/bin/python benchmarks/bench_materials.py
"""

from __future__ import annotations

import resource
import tempfile
import time
import tracemalloc
from pathlib import Path

from common import pass_times, print_renderers

ROOT = Path(__file__).resolve().parent.parent
RESOLUTION = (640, 360)
TARGET_RATIO = 2.0


def _scenes(folder: Path) -> dict:
    from fxval.scene.load import scene_from_dict
    from fxval.scenegen import metallic_roughness_scene, random_scene

    shapes = ("sphere", "box", "cylinder", "torus", "arch")
    return {"Blinn-Phong": scene_from_dict(random_scene(21, folder=folder, shapes=shapes), source="bench",
                                           base_dir=folder),
            "metallic-roughness": scene_from_dict(metallic_roughness_scene(21, folder=folder), source="bench",
                                                  base_dir=folder)}


BAKES = iter(range(1_000_000))


def _bake(scene):
    """A fresh bake of ``scene`` (renamed each time: the process keeps a scene's bake by its description)."""
    from fxval.scene.geometry import build_geometry

    return build_geometry(scene.model_copy(update={"name": f"{scene.name}_bake{next(BAKES)}"}))


def main() -> int:
    from fxval.cache import RenderCache
    from fxval.references import product, render_reference

    print_renderers()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        for label, scene in _scenes(folder).items():
            start = time.perf_counter()
            geometry = _bake(scene)
            bake_s = time.perf_counter() - start
            tracemalloc.start()
            _bake(scene)
            bake_peak = tracemalloc.get_traced_memory()[1]
            tracemalloc.stop()
            passes = pass_times("shading", "blinn_phong", geometry, RESOLUTION, "end_to_end", (0, 1))
            start = time.perf_counter()
            render_reference(product("direct"), geometry, RESOLUTION, spp=64, seed=0,
                             params={"shadows": False, "brdf": "blinn_phong"}, cache=RenderCache(folder / label))
            reference_s = time.perf_counter() - start
            rows.append((label, bake_s, bake_peak, passes, reference_s))
    peak_rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    lines = [f"{'materials':<20}{'bake s':>8}{'bake peak MB':>14}{'realtime ms':>13}{'reference s':>13}"]
    for label, bake_s, bake_peak, passes, reference_s in rows:
        lines.append(f"{label:<20}{bake_s:>8.2f}{bake_peak / 1e6:>14.1f}{sum(passes.values()):>13.1f}"
                     f"{reference_s:>13.2f}")
    (_, bp_bake, _, bp_passes, bp_ref), (_, mr_bake, _, mr_passes, mr_ref) = rows
    ratio = max(mr_bake / bp_bake, sum(mr_passes.values()) / sum(bp_passes.values()), mr_ref / bp_ref)
    lines.append(f"peak resident memory of the whole benchmark: {peak_rss / 1e9:.2f} GB")
    lines.append(f"metallic-roughness / Blinn-Phong, worst step: {ratio:.2f}x (target <= {TARGET_RATIO:g}x): "
                 f"{'met' if ratio <= TARGET_RATIO else 'MISSED'}")
    print("\n".join(lines))
    write_section("materials", f"generated scene seed 21 at 1 m, {RESOLUTION[0]}x{RESOLUTION[1]}", lines)
    return 0


def write_section(name: str, about: str, lines: list[str]) -> None:
    """Replace this benchmark's section of docs/performance.md (between its markers) with ``lines``."""
    from fxval.gl import renderer_info
    from fxval.mitsuba_env import active_choice

    path = ROOT / "docs" / "performance.md"
    text = path.read_text() if path.exists() else "# Performance\n\nWritten by the benchmarks in `benchmarks/`.\n"
    begin, end = f"<!-- {name}: begin -->", f"<!-- {name}: end -->"
    body = "\n".join([begin, f"## {name} (`benchmarks/bench_{name}.py`)", "",
                      f"{time.strftime('%Y-%m-%d')}, GL renderer {renderer_info()['gl_renderer']}, Mitsuba "
                      f"{active_choice().variant}; {about}.", "", "```", *lines, "```", end])
    if begin in text and end in text:
        text = text[:text.index(begin)] + body + text[text.index(end) + len(end):]
    else:
        text = text.rstrip("\n") + "\n\n" + body + "\n"
    path.parent.mkdir(exist_ok=True)
    path.write_text(text)


if __name__ == "__main__":
    raise SystemExit(main())
