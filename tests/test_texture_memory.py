"""A Sponza-class scene (scripts/make_courtyard.py build_sponza: 265k triangles, 109 primitives, 45 textures
of 1024x1024) bakes in the memory its images take as stored, not as float32 texels per material slot.

The scene is generated once per parameters under the render cache folder (never committed). And GL reads
such compact textures (8-bit samples) as it reads their float32 texels, mip levels included."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fxval.cache import default_cache_dir

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "scripts"))

import make_courtyard  # noqa: E402  (scripts/ is not a package)

# The peak is the process's own high-water mark (VmHWM): getrusage's ru_maxrss keeps the parent's from
# before the exec, and the parent (pytest) may have written the scene.
BAKE = """
import json, sys
import psutil
from fxval.scene import load_scene
from fxval.scene.geometry import build_geometry

def high_water():
    with open("/proc/self/status") as status:
        return next(int(line.split()[1]) * 1024 for line in status if line.startswith("VmHWM:"))

before = psutil.Process().memory_info().rss
geometry = build_geometry(load_scene(sys.argv[1]))
peak = high_water()
textures = geometry.textures.values()
print(json.dumps({
    "added": peak - before,
    "float_slots": sum(t.shape[0] * t.shape[1] * (16 if t.has_alpha else 12) for t in textures),
    "arrays": len({id(t.image) if t.compact else id(t) for t in textures}),
    "compact": sum(t.compact for t in textures), "slots": len(geometry.textures),
    "triangles": sum(len(m.indices) for m in geometry.meshes), "primitives": len(geometry.meshes),
    "masked": sum(geometry.material(m).alpha_mode == "MASK" for m in {m.material for m in geometry.meshes}),
}))
"""


def sponza_toml() -> Path:
    return make_courtyard.sponza_folder(default_cache_dir() / "generated")


def test_the_sponza_class_scene_is_sponza_sized():
    toml = sponza_toml()
    doc = json.loads(toml.with_name("sponza.gltf").read_text())
    assert len(doc["images"]) == 45 and len(doc["materials"]) >= 25
    sizes = {iio_size(toml.parent / image["uri"]) for image in doc["images"]}
    assert sizes == {(1024, 1024)}
    assert sum(m.get("alphaMode") == "MASK" for m in doc["materials"]) == 3


def iio_size(path: Path) -> tuple[int, int]:
    from PIL import Image

    with Image.open(path) as image:
        return image.size


@pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="reads the peak from /proc (Linux)")
def test_a_sponza_class_scene_bakes_in_less_memory_than_float_texels_per_slot():
    """Its peak resident memory added by the bake is under half what float32 texels per slot (12 bytes a
    texel, 16 with alpha) would hold alone: each image is decoded once, by content, and kept at 8 bits."""
    toml = sponza_toml()
    proc = subprocess.run([sys.executable, "-c", BAKE, str(toml)], capture_output=True, text=True, check=True)
    got = json.loads(proc.stdout.strip().splitlines()[-1])
    assert got["triangles"] >= 250_000 and got["primitives"] >= 100 and got["masked"] == 3
    assert got["compact"] == got["slots"]  # the file gives no factor that would change a texture's values
    assert got["arrays"] == 44  # 45 images, two of them byte-identical files: one array
    assert got["float_slots"] > 700e6
    assert got["added"] < got["float_slots"] / 2, got


def test_compact_textures_decode_as_the_float_path_does():
    """A compact texture's texels are those the float32 path makes of the same samples, to the bit."""
    from fxval.scene.model import MetallicRoughness
    from fxval.scene.textures import slot_texture

    rng = np.random.default_rng(3)
    pixels = (rng.random((16, 8, 4)) * 255).astype(np.uint8)
    pixels[0, 0, 3] = 10
    material = MetallicRoughness(model="metallic_roughness", alpha_mode="MASK", alpha_cutoff=0.5, base_color_texture={"image": "a.png"},
                                 metallic_roughness_texture={"image": "b.png"})
    for slot in ("base_color", "metallic_roughness"):
        compact = slot_texture("t", pixels, material, slot, "test")
        full = slot_texture("t", pixels, material, slot, "test", compact=False)
        assert compact.compact and not full.compact
        assert compact.texels.tobytes() == full.texels.tobytes()
        assert (compact.alpha is None) == (full.alpha is None)
        if full.alpha is not None:
            assert compact.alpha.tobytes() == full.alpha.tobytes()


def sampled_levels(tex, levels=(0, 1)) -> list[np.ndarray]:
    """The RGBA GL reads of ``tex`` (uploaded as the deferred renderer does) at texel centres of each mip
    level of ``levels``."""
    from fxval.gl import context
    from fxval.realtime.deferred import upload_texture

    ctx = context()
    prog = ctx.program(
        vertex_shader="#version 330\nin vec2 p; out vec2 uv; void main() { uv = p * 0.5 + 0.5; "
                      "gl_Position = vec4(p, 0.0, 1.0); }",
        fragment_shader="#version 330\nuniform sampler2D t; uniform float lod; in vec2 uv; out vec4 c; "
                        "void main() { c = textureLod(t, uv, lod); }")
    vbo = ctx.buffer(np.array([-1, -1, 1, -1, -1, 1, 1, 1], dtype="f4"))
    vao = ctx.vertex_array(prog, [(vbo, "2f", "p")])
    gl_texture = upload_texture(ctx, tex)
    # llvmpipe's anisotropic filter blends neighbouring texels even at one texel a pixel: read the levels.
    gl_texture.anisotropy = 1.0
    out = []
    h, w = tex.shape
    for level in levels:
        size = (w >> level, h >> level)
        target = ctx.texture(size, 4, dtype="f4")
        fbo = ctx.framebuffer([target])
        fbo.use()
        gl_texture.use(0)
        prog["t"], prog["lod"] = 0, float(level)
        vao.render(mode=ctx.TRIANGLE_STRIP)
        out.append(np.frombuffer(target.read(), dtype="f4").reshape(size[1], size[0], 4).copy())
        fbo.release()
        target.release()
    for obj in (gl_texture, vao, vbo, prog):
        obj.release()
    return out


def test_gl_reads_compact_textures_as_their_float_texels():
    """Level 0 and GL's own mip level 1 of a compact texture are those of its float32 texels: within half
    float's rounding (2^-11 relative at level 0) for sRGB images, which go up decoded, and exactly at level 0 (code /
    255) and within one 8-bit step at level 1 for linear ones (GL keeps their mip levels at 8 bits).
    Both are averaged in linear light."""
    from fxval.scene.textures import Texture

    rng = np.random.default_rng(5)
    image = (rng.random((32, 32, 4)) * 255).astype(np.uint8)
    # Level 1 of a half-float texture carries its texels' rounding and its own (llvmpipe truncates: one ulp);
    # that of an RGBA8 one is stored at 8 bits (llvmpipe's is within one code of the exact mean, not half).
    for srgb, level0, level1 in ((True, 2.0**-11, 2.0**-9), (False, 1e-6, 1.01 / 255)):
        compact = Texture("c", image=image, srgb=srgb, image_alpha=True, wrap="clamp")
        full = Texture("f", compact.texels, compact.alpha, wrap="clamp")
        got, want = sampled_levels(compact), sampled_levels(full)
        for level, (g, f), bound in zip((0, 1), zip(got, want), (level0, level1)):
            scale = np.maximum(np.abs(f), 1e-3) if srgb else 1.0
            assert np.max(np.abs(g - f) / scale) <= bound, (srgb, level)
        box = compact.texels.reshape(16, 2, 16, 2, 3).mean(axis=(1, 3))
        assert np.max(np.abs(want[1][..., :3] - box)) < 1e-5  # the float upload's level 1: a linear-light box
