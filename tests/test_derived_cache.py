"""Derived values (metrics, noise floors, figures, plots, viewer data) are cached by content (fxval.derived).

The run tests render a few cases at a small size three times into one new, real cache: a first run
(everything computed), a warm one (nothing derived is
computed: every value comes from the cache) and one with the derived entries refused (everything derived
computed again from the same renders). Cached and recomputed values must be identical, bit for bit, for
every derived kind; the one exception is a plot that shows ms (fur's shell-count sweep), whose cached
picture shows the ms measured when it was made (``plots_measured_at``), and a recomputed one new ms.
"""

from __future__ import annotations

import json
import math
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from fxval import derived
from fxval.cache import RenderCache
from fxval.effects import effect

RESOLUTION = (64, 36)  # the claim is about caching, not about size
# An effect and mode for each kind of derived value: a mask (ssao), figures that render more ground truth
# (dof's discs), plots (bloom's PSF profile, fur's shell-count sweep, which renders frames of its own).
EFFECTS = {"ssao": "isolated", "dof": "isolated", "bloom": "isolated", "fur": "end_to_end"}
TIMED_PLOTS = {"shell_count_sweep.png"}  # plots that show measured ms: equal only when cached


class CountingCache(RenderCache):
    """The render cache, counting the derived entries it serves and stores by kind; with
    ``refuse_derived`` it serves renders only, so every derived value is computed again."""

    def __init__(self, root: Path, *, refuse_derived: bool = False):
        super().__init__(root)
        self.refuse_derived = refuse_derived
        self.served: Counter = Counter()
        self.stored: Counter = Counter()

    def load(self, key, *, valid=None):
        hit = super().load(key, valid=valid)
        record = hit[1].get("derived") if hit is not None else None
        if isinstance(record, dict):
            if self.refuse_derived:
                return None
            self.served[record["kind"]] += 1
        return hit

    def store(self, key, arrays, info):
        if "derived" in info:
            self.stored[info["derived"]["kind"]] += 1
        super().store(key, arrays, info)


def _specs():
    from fxval.run import plan

    return [spec for name, mode in EFFECTS.items()
            for spec in plan([name], variants=[next(iter(effect(name).variants))], mode=mode, resolution=RESOLUTION)]


@pytest.fixture(scope="module")
def three_runs(tmp_path_factory):
    from fxval.run import run

    root = tmp_path_factory.mktemp("derived")
    folder = root / "cache"
    specs = _specs()
    runs = {}
    for name, refuse in (("first", False), ("warm", False), ("recomputed", True)):
        cache = CountingCache(folder, refuse_derived=refuse)
        # --exr: the obtained images' files are derived and cached too.
        runs[name] = (run(specs, root / name, cache=cache, quiet=True, exr=True), cache, root / name)
    return runs


def _derived_fields(result) -> list[str]:
    """Every derived value of a run's cases, as exact text (NaN and infinities included)."""
    return [json.dumps([c.effect, c.variant, c.mode, c.metrics, c.noise_floor, c.figures, c.not_measurable,
                        c.mask_fraction, c.status], allow_nan=True) for c in result.cases]


def _files(folder: Path) -> dict[str, bytes]:
    """The viewer scripts, pictures and EXRs of a report, by path."""
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.suffix in {".js", ".png", ".exr"} and "assets" not in p.relative_to(folder).parts}


def test_a_warm_run_computes_nothing_derived(three_runs):
    result, cache, _ = three_runs["warm"]
    assert all(c.status != "error" for c in result.cases), [c.error for c in result.cases]
    assert cache.stored == Counter()  # nothing computed
    cases = result.cases
    with_plots = [c for c in cases if any(k.startswith("plot_") for k in c.images)]
    # The comparison and the noise floor of each case, and doing nothing's comparison that each case's skill
    # reads (none more for the identity case, whose own comparison it is).
    skilled = sum(1 for c in cases if c.skill_identity is not None and c.variant != c.skill_identity)
    assert skilled == len(cases) - 1  # all but ssao's flat, the identity
    assert cache.served["metrics"] == 2 * len(cases) + skilled
    # The figures of each case, and doing nothing's figures that the cases of an effect with error figures
    # read for those figures' skill, once for all the cases of one scene and mode (DoF's CoC error).
    zero_figures = len({(c.effect, c.scene, c.mode) for c in cases
                        if effect(c.effect).error_figures and c.variant != c.skill_identity})
    assert zero_figures == 2  # dof on atrium and on atrium_far_focus
    assert cache.served["figures"] == sum(1 for c in cases if c.figures or c.not_measurable) + zero_figures
    # Every case of an effect with plots reads its plots from the cache (an empty set where the effect draws none
    # on the case's scene: fur's sweep is not drawn on its failure scenes); bloom's profile and fur's sweep.
    assert cache.served["plots"] == sum(1 for c in cases if effect(c.effect).plots is not None)
    assert len(with_plots) >= 2 and any(c.effect == "fur" and c.scene in effect("fur").failure_scenes
                                        and not any(k.startswith("plot_") for k in c.images) for c in cases)
    views = sum(1 for c in cases for k in c.images if k.endswith("_view"))
    assert cache.served["view"] == views - (len(cases) - len({c.images["reference_view"] for c in cases}))
    assert cache.served["error picture"] == len(cases)
    assert cache.served["cost chart"] == len(EFFECTS)  # the report's FLIP against ms, one per effect
    assert all(c.timings["plots_cached"] for c in with_plots)


def test_cached_derived_values_are_the_recomputed_ones(three_runs):
    first, warm, recomputed = (three_runs[name] for name in ("first", "warm", "recomputed"))
    assert recomputed[1].served == Counter()  # really recomputed: every kind stored anew
    assert set(recomputed[1].stored) == {"metrics", "figures", "plots", "view", "error picture",
                                         "error thumbnail", "obtained", "cost chart"}
    assert _derived_fields(warm[0]) == _derived_fields(recomputed[0]) == _derived_fields(first[0])
    warm_files, recomputed_files = _files(warm[2]), _files(recomputed[2])
    for name in ("radial_profile.png", "shell_count_sweep.png", "flip.view.js", "mask.view.js", "error.png", "thumbnail.png",
                 ".exr"):
        assert any(n.endswith(name) for n in warm_files), name
    assert warm_files.keys() == recomputed_files.keys() == _files(first[2]).keys()
    differ = [n for n in warm_files if warm_files[n] != recomputed_files[n]]
    assert {Path(n).name for n in differ} <= TIMED_PLOTS


def test_cached_frames_and_plots_say_when_their_ms_were_measured(three_runs):
    first, warm, recomputed = (three_runs[name][0] for name in ("first", "warm", "recomputed"))
    for before, after, again in zip(first.cases, warm.cases, recomputed.cases):
        assert after.timings["realtime_cached"] and again.timings["realtime_cached"]
        assert after.timings["realtime_ms"] == before.timings["realtime_ms"]  # as measured then
        assert after.timings["realtime_measured_at"] == before.timings["realtime_measured_at"] is not None
        if "plots_measured_at" in after.timings:
            assert after.timings["plots_cached"] and not again.timings["plots_cached"]
            assert after.timings["plots_measured_at"] == before.timings["plots_measured_at"]
            assert again.timings["plots_measured_at"] >= after.timings["plots_measured_at"]


# ---- the layer itself ------------------------------------------------------------------------------


def _count_calls(value):
    calls = []

    def compute():
        calls.append(1)
        return derived.Derived(value, {"map": np.arange(6, dtype=np.float32).reshape(2, 3)})

    return compute, calls


def test_values_come_back_exactly_and_any_input_or_code_change_recomputes(tmp_path):
    cache = RenderCache(tmp_path)
    image = np.linspace(0, 1, 48, dtype=np.float32).reshape(4, 4, 3)
    value = {"ssim": 0.1 + 0.2, "psnr": math.inf, "nan": math.nan, "neg": -0.0, "list": [1, "a", None]}
    compute, calls = _count_calls(value)
    first = derived.cached(cache, "metrics", inputs={"a": image, "m": None}, code="c1", compute=compute)
    again = derived.cached(cache, "metrics", inputs={"a": image.copy(), "m": None}, code="c1", compute=compute)
    assert len(calls) == 1 and again.cached and not first.cached
    assert again.value["ssim"] == 0.1 + 0.2 and again.value["psnr"] == math.inf and math.isnan(again.value["nan"])
    assert math.copysign(1, again.value["neg"]) == -1 and again.value["list"] == [1, "a", None]
    assert again.computed_at == first.computed_at
    np.testing.assert_array_equal(again.arrays["map"], first.arrays["map"])
    changed = image.copy()
    changed[3, 3, 2] = np.nextafter(changed[3, 3, 2], 2)  # one value, one ulp
    for inputs, code in (({"a": changed, "m": None}, "c1"), ({"a": image, "m": None}, "c2"),
                         ({"a": image.astype(np.float64), "m": None}, "c1"), ({"a": image}, "c1"),
                         ({"a": image, "m": np.ones((4, 4), bool)}, "c1")):
        derived.cached(cache, "metrics", inputs=inputs, code=code, compute=compute)
    assert len(calls) == 6
    derived.cached(cache, "figures", inputs={"a": image, "m": None}, code="c1", compute=compute)
    assert len(calls) == 7  # the kind is part of the key


def test_an_entry_whose_record_names_other_inputs_is_not_trusted(tmp_path):
    cache = RenderCache(tmp_path)
    image = np.zeros((2, 2, 3), np.float32)
    key, identity = derived._key_and_record("metrics", {"a": image}, "c1")
    forged = {**identity, "inputs": {"a": derived.input_digest(np.ones((2, 2, 3), np.float32))}, "value": 42}
    cache.store(key, {}, {"derived": forged})  # filed under this key, but made from other pixels
    compute, calls = _count_calls(7)
    assert derived.cached(cache, "metrics", inputs={"a": image}, code="c1", compute=compute).value == 7
    assert len(calls) == 1
    assert derived.cached(cache, "metrics", inputs={"a": image}, code="c1", compute=compute).cached


def test_files_come_back_into_the_folder_they_are_asked_for(tmp_path):
    cache = RenderCache(tmp_path / "cache")
    writes = []

    def write(scratch: Path):
        writes.append(1)
        (scratch / "plot.png").write_bytes(b"\x89PNG bytes")
        return {"plot_x": "plot.png"}

    for folder in (tmp_path / "a", tmp_path / "b"):
        folder.mkdir()
        made = derived.cached_files(cache, "plots", inputs={"n": 1}, code="c", folder=folder, write=write)
        assert made.value == {"plot_x": "plot.png"} and (folder / "plot.png").read_bytes() == b"\x89PNG bytes"
    assert len(writes) == 1 and made.cached


def test_the_code_digest_follows_the_closure_and_the_libraries():
    base = derived.code_digest("fxval.compare")
    assert base == derived.code_digest("fxval.compare")
    assert base != derived.code_digest("fxval.viewdata")
    assert base != derived.code_digest("fxval.compare", parts={"gl": "another renderer"})
    assert "flip-evaluator" in derived.LIBRARIES and "scikit-image" in derived.LIBRARIES


def test_a_warm_run_loads_neither_trimesh_nor_mitsuba(tmp_path):
    """Everything cached (renders, the baked scene, derived values): the run needs the choice of Mitsuba
    variant for its keys but not Mitsuba itself, and the baked geometry but not trimesh (1.4 s and 1.8 s of
    a warm run's start before: the closure's spec lookups imported fxval.mitsuba_bsdf, and geometry imported
    trimesh at its top). The first run loads both (it renders and bakes)."""
    import os
    import subprocess
    import sys

    code = ("import sys; from fxval.cli import main; "
            f"status = main(['run', '--effects', 'shading', '--res', '64x36', '--quiet', '--out', {str(tmp_path / 'out')!r}]); "
            "print(status, sorted(m for m in ('trimesh', 'mitsuba', 'drjit') if m in sys.modules))")
    env = {**os.environ, "FXVAL_CACHE_DIR": str(tmp_path / "cache")}

    def run() -> str:
        proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300)
        assert proc.returncode == 0, proc.stderr
        return proc.stdout.strip().splitlines()[-1]

    assert run() == "0 ['drjit', 'mitsuba', 'trimesh']"
    assert run() == "0 []"
