"""Choosing the Mitsuba variant and libLLVM, and `fxval info` / `effects` / `scenes`."""

from __future__ import annotations

import os
import subprocess
import sys

from fxval.mitsuba_env import _llvm_version, _probe, active_choice, libllvm_candidates


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "fxval.cli", *args], capture_output=True, text=True,
                          timeout=300)


def test_a_libllvm_that_aborts_dr_jit_is_rejected_without_killing_us(tmp_path):
    """Debian's LLVM 15 and 16 abort Dr.Jit's process; the probe runs them in a subprocess.

    Where no such library is installed, a file that is not a library stands in for one.
    """
    bad = [p for p in libllvm_candidates() if _llvm_version(p)[0] in (15, 16)]
    if not bad:
        fake = tmp_path / "libLLVM-15.so"
        fake.write_text("not a library")
        bad = [str(fake)]
    ok, why = _probe("llvm_ad_rgb", bad[0])
    assert not ok
    assert why  # a reason is recorded for `fxval info`


def test_the_chosen_variant_renders_and_says_why():
    choice = active_choice()
    assert choice.variant in ("cuda_ad_rgb", "llvm_ad_rgb", "scalar_rgb")
    assert any("works" in r for r in choice.reasons)
    if choice.variant == "llvm_ad_rgb":
        assert choice.libllvm and os.path.exists(choice.libllvm)
        assert _llvm_version(choice.libllvm)[0] not in (15, 16)


def test_info_names_renderer_and_variant():
    proc = _cli("info")
    assert proc.returncode == 0, proc.stderr
    assert "gl_renderer:" in proc.stdout
    assert f"mitsuba_variant: {active_choice().variant}" in proc.stdout
    assert "why:" in proc.stdout


def test_effects_and_scenes_are_listed():
    effects = _cli("effects")
    assert effects.returncode == 0
    for line in ("shading:", "  blinn_phong:", "shadows:", "  hard:", "  pcf:"):
        assert line in effects.stdout
    scenes = _cli("scenes")
    assert scenes.returncode == 0
    assert "atrium:" in scenes.stdout and "calibration:" in scenes.stdout


def test_every_scene_file_validates():
    from pathlib import Path

    from fxval.scene import load_scene
    from fxval.scene.geometry import build_geometry

    files = sorted((Path(__file__).parent.parent / "scenes").glob("*.toml"))
    assert files
    for f in files:
        assert build_geometry(load_scene(f)).meshes
