"""Time and peak memory of a Sponza-class scene, from an empty render cache: the scene of
scripts/make_courtyard.py's build_sponza (265k triangles, 109 primitives, 45 textures of 1024x1024, alpha-masked
foliage), written once under the render cache folder (``generated/``, by its parameters), then

1. ``fxval scene`` on it (load, bake, the 640x360 realtime preview), and
2. ``fxval run --effects shading --res 320x180`` (draft): its realtime and reference stages as results.json
   times them,

each in a process of its own with an empty render cache: wall seconds and the process's peak resident set
size (its rusage); then 3. every effect that applies (``fxval run --scene``, draft) at 640x360 and at 320x180,
cold, with this checkout only, against their targets (640x360: at most 6 minutes and 3 GB; 320x180: at
most 2 minutes). ``--no-all-effects`` leaves step 3 out. A third pass, in this process, profiles where the memory goes: the baked scene's texture
and geometry bytes, and the resident memory added by the GL textures and by Mitsuba's BSDFs of every
material. ``--baseline DIR`` runs steps 1 and 2 also with the fxval of another checkout (its ``src`` on
PYTHONPATH, its ``realtime`` and ``reference`` folders as fxval's), side by side. Prints the table and writes it to docs/performance.md (its own
section). Targets: ``fxval scene`` in at most 10 s and 1.5 GB.

    .venv/bin/python benchmarks/bench_sponza.py [--baseline DIR]

The machine's other load makes the seconds noisy; peak memory is steadier.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from bench_materials import write_section
from common import print_renderers

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "scripts"))
SCENE_TARGET_S, SCENE_TARGET_BYTES = 10.0, 1.5e9
ALL_EFFECTS_TARGETS = {"640x360": (360.0, 3e9), "320x180": (120.0, None)}  # (wall s, peak RSS bytes or None)


def stage(args: list[str], code: Path | None, cache: Path) -> tuple[float, int, dict]:
    """One fxval command in its own process with render cache ``cache`` (and the fxval of checkout
    ``code``, else this one): (wall s, its peak RSS in bytes, results.json's stages_s where it wrote one)."""
    env = {**os.environ, "FXVAL_CACHE_DIR": str(cache)}
    overlay = ""
    if code is not None:
        env["PYTHONPATH"] = str(code / "src")
        # Its effects and ground truths (fxval.realtime, fxval.reference) are the checkout's folders of those
        # names, as its editable install maps them.
        overlay = f"import fxval; fxval.__path__.append({str(code)!r})\n"
    # The process's own high-water mark (VmHWM): getrusage's ru_maxrss keeps this process's from before the exec.
    wrapper = (overlay + "import runpy, sys; sys.argv = ['fxval'] + sys.argv[1:]\n"
               "try:\n    runpy.run_module('fxval.cli', run_name='__main__')\n"
               "finally:\n    print('PEAK_RSS', next(int(l.split()[1]) * 1024 for l in open('/proc/self/status') "
               "if l.startswith('VmHWM:')), file=sys.stderr)\n")
    start = time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", wrapper, *args], env=env, capture_output=True, text=True)
    wall = time.perf_counter() - start
    if proc.returncode not in (0, 1):
        sys.exit(f"fxval {args[0]} failed ({proc.returncode}): {proc.stderr.strip()[-2000:]}")
    peak = int(next(line.split()[1] for line in reversed(proc.stderr.splitlines()) if line.startswith("PEAK_RSS")))
    stages = {}
    if "--out" in args:
        results = Path(args[args.index("--out") + 1]) / "results.json"
        stages = json.loads(results.read_text()).get("stages_s", {}) if results.exists() else {}
    return wall, peak, stages


def all_effects(toml: Path, tmp: Path) -> list[str]:
    """Every applicable effect on the scene at each resolution of :data:`ALL_EFFECTS_TARGETS`, cold: wall,
    peak RSS and stage seconds against the targets."""
    lines = [f"every applicable effect, draft, cold  {'wall s':>8}{'peak GB':>9}   stages s"]
    for res, (wall_target, bytes_target) in ALL_EFFECTS_TARGETS.items():
        wall, peak, stages = stage(["run", "--quiet", "--scene", str(toml), "--res", res, "--quality", "draft",
                                    "--out", str(tmp / f"all_{res}")], None, tmp / f"cache_all_{res}")
        met = wall <= wall_target and (bytes_target is None or peak <= bytes_target)
        target = f"<= {wall_target / 60:g} min" + (f", <= {bytes_target / 1e9:g} GB" if bytes_target else "")
        lines.append(f"  {res:<35}{wall:>8.1f}{peak / 1e9:>9.2f}   "
                     + ", ".join(f"{k} {v:.1f}" for k, v in stages.items())
                     + f"   target {target}: {'met' if met else 'MISSED'}")
    return lines


def profile(toml: Path) -> list[str]:
    """Where the memory goes, in this process: the bake, then the GL textures, then Mitsuba's BSDFs."""
    import psutil

    from fxval.gl import context
    from fxval.mitsuba_scene import material_bsdf, register_bsdfs
    from fxval.scene import load_scene
    from fxval.scene.geometry import build_geometry

    from fxval.realtime.deferred import upload_texture

    process = psutil.Process()
    rss = [process.memory_info().rss]
    geometry = build_geometry(load_scene(str(toml)))
    rss.append(process.memory_info().rss)
    distinct = {id(t.image) if t.compact else id(t): t.nbytes for t in geometry.textures.values()}
    compact = sum(t.compact for t in geometry.textures.values())
    meshes = sum(a.nbytes for m in geometry.meshes for a in (m.positions, m.normals, m.uvs, m.indices, m.tangents)
                 if a is not None)
    ctx = context()
    uploaded = {}
    for tex in geometry.textures.values():  # as the deferred renderer shares them
        key = (id(tex.image), tex.srgb, tex.image_alpha, tex.wrap) if tex.compact else id(tex)
        if key not in uploaded:
            uploaded[key] = upload_texture(ctx, tex)
    ctx.finish()
    rss.append(process.memory_info().rss)
    register_bsdfs()
    shared: dict = {}
    bsdfs = [material_bsdf(geometry, name, shared=shared) for name in sorted({m.material for m in geometry.meshes})]
    rss.append(process.memory_info().rss)
    del bsdfs
    for t in uploaded.values():
        t.release()
    return [f"textures: {len(geometry.textures)} slot textures ({compact} of them 8-bit), {len(distinct)} "
            f"distinct arrays of {sum(distinct.values()) / 1e6:.0f} MB; geometry arrays {meshes / 1e6:.0f} MB",
            f"resident memory added: bake {(rss[1] - rss[0]) / 1e6:.0f} MB, {len(uploaded)} GL textures "
            f"{(rss[2] - rss[1]) / 1e6:.0f} MB, Mitsuba BSDFs of every material {(rss[3] - rss[2]) / 1e6:.0f} MB"]


def main() -> int:
    import make_courtyard

    from fxval.cache import default_cache_dir

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--baseline", type=Path, help="another checkout whose fxval runs the same steps, side by side")
    p.add_argument("--sections", type=int, default=1600, help="sections per column (1600: about 265k triangles)")
    p.add_argument("--no-all-effects", dest="all_effects", action="store_false",
                   help="leave out the runs of every applicable effect")
    args = p.parse_args()
    print_renderers()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        start = time.perf_counter()
        toml = make_courtyard.sponza_folder(default_cache_dir() / "generated", sections=args.sections)
        made_s = time.perf_counter() - start
        codes = {"this checkout": None} | ({"baseline": args.baseline.resolve()} if args.baseline else {})
        rows = {}
        for label, code in codes.items():
            name = label.replace(" ", "_")
            scene = stage(["scene", str(toml), "--preview", str(tmp / f"{name}.png")], code, tmp / f"cache_{name}")
            run = stage(["run", "--quiet", "--scene", str(toml), "--effects", "shading", "--res", "320x180",
                         "--quality", "draft", "--out", str(tmp / f"out_{name}")], code, tmp / f"cache_run_{name}")
            rows[label] = (scene, run)
        lines = [f"scene {toml.parent.name} (written or found in {made_s:.1f} s)",
                 f"{'fxval':<15}{'scene s':>9}{'scene GB':>10}{'shading s':>11}{'realtime s':>12}{'reference s':>13}"
                 f"{'shading GB':>12}"]
        for label, ((scene_s, scene_rss, _), (run_s, run_rss, stages)) in rows.items():
            lines.append(f"{label:<15}{scene_s:>9.1f}{scene_rss / 1e9:>10.2f}{run_s:>11.1f}"
                         f"{stages.get('realtime', float('nan')):>12.1f}{stages.get('reference', float('nan')):>13.1f}"
                         f"{run_rss / 1e9:>12.2f}")
        if args.all_effects:
            lines += all_effects(toml, tmp)
        lines += profile(toml)
    (scene_s, scene_rss, _), _ = rows["this checkout"]
    met = scene_s <= SCENE_TARGET_S and scene_rss <= SCENE_TARGET_BYTES
    lines.append(f"fxval scene target <= {SCENE_TARGET_S:g} s and <= {SCENE_TARGET_BYTES / 1e9:g} GB: "
                 f"{'met' if met else 'MISSED'} (seconds are noisy: the machine is shared)")
    print("\n".join(lines))
    write_section("sponza", "Sponza-class scene (scripts/make_courtyard.py build_sponza), each command cold in "
                  "its own process", lines)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
