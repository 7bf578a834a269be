"""A cached render is reused only when nothing that produced it changed (``fxval.provenance``).

The end-to-end test works on a temporary copy of fxval (``src/fxval`` with ``realtime/`` and
``reference/`` inside it, first on ``PYTHONPATH``): for each file it renders a few effects at a small
size until everything is cached, edits the file (a comment appended: the code still does the same) and
runs again, reading ``reference_cached`` / ``realtime_cached`` of each case in ``results.json``. Each edit
must re-render what depends on the file, and nothing else.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from fxval.provenance import module_closure, source_files

CHECKOUT = Path(__file__).resolve().parents[1]


def test_closures_hold_what_each_product_imports():
    fur_ref = module_closure("fxval.reference.fur")
    assert "fxval.fur_strands" in fur_ref  # the strands the ground truth grows (and the shells evaluate)
    for name in ("fxval.reference.thinlens", "fxval.reference.bloom"):
        assert "fxval.reference.direct" in module_closure(name)
    assert "fxval.optics" in module_closure("fxval.realtime.bloom")  # target_psf, the reference's own
    assert "fxval.optics" in module_closure("fxval.reference.bloom")
    assert "fxval.optics" in module_closure("fxval.realtime.dof")  # horizontal_fov, CoC
    assert "fxval.realtime.deferred" in module_closure("fxval.realtime.dof")  # the lit frame it reads
    assert "fxval.realtime.dof" not in module_closure("fxval.realtime.ssao")
    assert "fxval.run" not in module_closure("fxval.realtime.ssao")  # the harness does not produce renders


def test_no_render_calls_what_its_digest_leaves_out(tmp_path):
    """The render digests leave out the modules that only measure (MEASURING_MODULES: fxval.compare), so
    that editing a metric re-renders nothing: no function of theirs may run while any effect renders its
    realtime frame or any reference renders, in every mode (a profiler notes each call)."""
    import fxval.compare
    from fxval.cache import RenderCache
    from fxval.effects import Effect
    from fxval.provenance import MEASURING_MODULES
    from fxval.references import _RenderHere
    from fxval.run import plan, run

    watched = {sys.modules[name].__file__ for name in MEASURING_MODULES}
    assert fxval.compare.__file__ in watched
    calls: list[str] = []

    def profiler(frame, event, arg):
        if event == "call" and frame.f_code.co_filename in watched:
            calls.append(frame.f_code.co_name)

    def watching(method):
        def watched_method(self, *args, **kwargs):
            previous = sys.getprofile()
            sys.setprofile(profiler)
            try:
                return method(self, *args, **kwargs)
            finally:
                sys.setprofile(previous)
        return watched_method

    specs, seen = [], set()
    for spec in plan(resolution=(96, 54)):
        if (spec.effect, spec.mode) not in seen:  # one case of each effect in each of its modes
            seen.add((spec.effect, spec.mode))
            specs.append(spec)
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(Effect, "render", watching(Effect.render))
        patch.setattr(_RenderHere, "wait", watching(_RenderHere.wait))  # prepares and renders a reference
        # Into a report folder, so that the plots are made too (fur's shell-count sweep renders frames).
        result = run(specs, tmp_path / "report", cache=RenderCache(tmp_path / "cache"), quiet=True)
    assert {c.effect for c in result.cases} >= {"shading", "shadows", "ssao", "dof", "bloom", "fur"}
    assert "plot_shell_count_sweep" in next(c for c in result.cases if c.effect == "fur").images
    assert not [c.error for c in result.cases if c.status == "error"]
    assert calls == [], f"rendering called {sorted(set(calls))} of {sorted(MEASURING_MODULES)}"


NEUTRAL = {"fxval.optics", "fxval.fur_strands"}  # what both sides share


def test_no_import_cycle_between_the_realtime_and_the_reference_side():
    """No reference imports the realtime side, no effect the reference side, and no effect another
    effect: they share only the neutral modules (and the realtime pipeline, not an effect)."""
    from fxval.effects import effects
    from fxval.provenance import declaring_module
    from fxval.references import products

    references = [declaring_module(p, "REFERENCE") for p in products().values()]
    realtime = [declaring_module(e, "EFFECT") for e in effects().values()]
    assert len(references) >= 5 and len(realtime) >= 6
    for name in references:
        closure = set(module_closure(name))
        assert not {m for m in closure if m.startswith("fxval.realtime.")}, name
    for name in realtime:
        closure = set(module_closure(name))
        assert not {m for m in closure if m.startswith("fxval.reference.")}, name
        assert not (closure & set(realtime)) - {name}, name  # no effect reads another's declarations
    assert NEUTRAL <= {m for name in references + realtime for m in module_closure(name)}


def test_data_files_of_packages_count_and_other_variants_glsl_does_not(tmp_path):
    here = CHECKOUT / "realtime" / "ssao"
    own = tmp_path / "mine.glsl"
    own.write_text("float ambient_occlusion() { return 1.0; }\n")
    files = {p.resolve() for p in source_files("fxval.realtime.ssao", extra=(own,),
                                               exclude=(here / "sphere.glsl",)).values()}
    assert (CHECKOUT / "realtime" / "deferred" / "gbuffer.frag").resolve() in files
    assert (here / "ao.frag").resolve() in files
    assert own.resolve() in files
    assert (here / "sphere.glsl").resolve() not in files
    assert (here / "thresholds.toml").resolve() not in files  # bounds judge renders, never change one


@pytest.fixture(scope="module")
def fxval_copy(tmp_path_factory):
    """A copy of fxval that a subprocess imports instead of the installed one, and a warm cache."""
    root = tmp_path_factory.mktemp("copy")
    pkg = root / "lib" / "fxval"
    shutil.copytree(CHECKOUT / "src" / "fxval", pkg, ignore=shutil.ignore_patterns("__pycache__"))
    for sub in ("realtime", "reference"):
        shutil.copytree(CHECKOUT / sub, pkg / sub, ignore=shutil.ignore_patterns("__pycache__"))
    env = {**os.environ, "PYTHONPATH": str(root / "lib"), "FXVAL_CACHE_DIR": str(root / "cache")}

    def run(effects: str) -> dict[str, tuple[bool, bool]]:
        out = root / "out"
        proc = subprocess.run([sys.executable, "-m", "fxval.cli", "run", "--effects", effects, "--res", "64x36",
                               "--quiet", "--out", str(out)], capture_output=True, text=True, env=env, cwd=root,
                              timeout=600)
        assert proc.returncode in (0, 1), proc.stderr[-3000:]
        doc = json.loads((out / "results.json").read_text())
        assert Path(doc["cases"][0]["images"]["reference_view"]).parts  # the copy wrote the report
        return {f"{c['effect']}/{c['variant']}/{c['mode']}": (c["timings"]["reference_cached"],
                                                             c["timings"]["realtime_cached"]) for c in doc["cases"]}

    check = subprocess.run([sys.executable, "-c", "import fxval, sys; print(fxval.__file__)"], env=env,
                           capture_output=True, text=True, check=True)
    assert Path(check.stdout.strip()).is_relative_to(root)  # the subprocesses import the copy
    return pkg, run


def _edit(path: Path) -> None:
    comment = "// edited\n" if path.suffix in {".glsl", ".frag", ".vert"} else "# edited\n"
    path.write_text(path.read_text() + comment)


@pytest.mark.parametrize("edited, effects, rerendered_references, rerendered_realtime", [
    # Both fur sides grow their strands from fxval/fur_strands.py (the ground truth is stale without it).
    ("fur_strands.py", "fur,ssao", {"fur"}, {"fur"}),
    # thinlens and bloom import reference/direct; the realtime side does not.
    ("reference/direct/__init__.py", "dof,bloom,ssao", {"dof", "bloom"}, set()),
    # The PSF, field of view and circle of confusion of both sides are fxval/optics.py's (the thin lens
    # ground truth is Mitsuba's sensor, which uses none of it; the GL projection uses its vertical fov).
    ("optics.py", "bloom,dof,ssao", {"bloom"}, {"dof", "bloom", "ssao"}),
    ("reference/bloom/__init__.py", "bloom,dof", {"bloom"}, set()),
    # The lit frame (the deferred pipeline's BRDF and PCF) feeds DoF and bloom end to end; shadows/hard
    # does not use pcf.glsl.
    ("realtime/deferred/pcf.glsl", "shadows,dof", set(), {"shadows/pcf", "dof"}),
    # One variant's GLSL re-renders the variants that use it, no other case.
    ("realtime/ssao/gtao.glsl", "ssao,dof", set(), {"ssao/gtao", "ssao/gtao_blur"}),
    # Every shadows variant draws the unshadowed frame too (its visibility figures), as shading draws its
    # own; shadows' none, doing nothing, has a copy of that GLSL of its own, which renders it alone again.
    ("realtime/deferred/unshadowed.glsl", "shadows,shading", set(), {"shadows", "shading"}),
    ("realtime/shadows/none.glsl", "shadows,shading", set(), {"shadows/none"}),
    ("realtime/deferred/gbuffer.frag", "shading,ssao", set(), {"shading", "ssao"}),
    # The metrics (and the figures' metrics) are measured again; no frame and no reference renders again.
    ("compare.py", "ssao", set(), set()),
])
def test_an_edit_renders_again_exactly_what_depends_on_it(fxval_copy, edited, effects, rerendered_references,
                                                         rerendered_realtime):
    pkg, run = fxval_copy
    run(effects)  # renders what earlier edits (or none) left to render: now all of it is cached
    _edit(pkg / edited)
    cached = run(effects)

    def hit(case: str, names: set[str]) -> bool:
        return any(case == n or case.startswith(n + "/") for n in names)

    for case, (ref_cached, rt_cached) in cached.items():
        assert ref_cached != hit(case, rerendered_references), (edited, case, "reference", ref_cached)
        assert rt_cached != hit(case, rerendered_realtime), (edited, case, "realtime", rt_cached)
