"""Typed results of a validation run, and ``results.json``, the contract that CI scripts read.

``results.json`` (schema_version 5; 4 had the viewer's data as 8-bit RGBE, the EXRs with --exr only and
no "error_exr", "realtime_png" and "reference_png" images, and is read as before; 3 had no "unjudged"
status and no structured "bounds" and "checks"; 2 had no "status" and "error" per case, and could hold NaN and Infinity tokens; 1 had PNG previews and
always-written EXRs in "images"). It is strict JSON: a value that is not finite (a PSNR of identical
images, a figure that could not be measured) is written as null::

    {
      "schema_version": 5,
      "command": the command line that reproduces the run,
      "stages_s": {"setup", "reference", "realtime", "metrics", "plots", "report"}: wall seconds per stage
          (setup: the scenes loaded and every program checked; metrics: the figures too; plots: the
          effects' plots, which may render frames of their own),
      "sweep": {"effect", "variant", "params": {name: [values]}, "charts": [paths]}  (fxval sweep only),
      "shared_passes": [{"key", "product", "scene", "resolution": [w, h], "frames": [warm-up, timed],
                         "ms": {pass: ms, ..., "total": ms}, "cases": [case ids]}]: each render of a
          realtime product that cases read (the deferred pipeline's lit frame "lit", its G-buffer
          "gbuffer"; fxval.effects.RealtimeProduct), reported once: it is rendered once for all the cases
          that read it (named in "cases", and by "key" in their timings' "shared"), so its passes are in
          no case's "realtime_ms". A file without "shared_passes" (written before it was) held those
          passes inside each reading case's "realtime_ms",
      "environment": {"gl_renderer", "gl_vendor", "gl_version", "realtime_timing", "mitsuba_variant",
                      "mitsuba_version", "drjit_version", "libllvm", "fxval_version", "python", "machine"},
          realtime_timing: "timer_query" (GPU time) or "wall_clock" (a software rasterizer, whose timer
          queries miss its deferred work; each pass is then timed to its finish),
      "cases": [{
        "effect", "variant", "scene", "mode": "end_to_end" | "isolated", "resolution": [w, h],
        "quality": "draft" | "final",
        "params": {name: value}: the variant's parameters (uniforms), with the case's overrides,
        "options": {name: value}: the variant's options (fxval.effects.Option, e.g. fur's "fins"), which
            choose its passes rather than set a uniform,
        "mask": name or null, "mask_fraction": fraction of pixels counted,
        "metrics": {"ssim", "psnr", "rmse", "relmse", "flip"},
        "noise_floor": {same keys: the metrics between two references with independent seeds},
        "skill": {"ssim", "rmse", "relmse", "flip"}: 1 - error / error of doing nothing (the effect's identity
            variant on the same scene, mode, resolution, quality and mask; SSIM's error is 1 - SSIM; PSNR has
            none, it is the RMSE on a log scale), null where not measurable (fxval.skill); 0 for the identity;
            and "figures.NAME" for each of the effect's error figures (DoF's "figures.coc_error_px"),
        "skill_noise_share": {same keys}: the noise floor's error over doing nothing's (a skill within it of
            0 is no difference from doing nothing),
        "skill_grade": "better" | "mixed" | "no_difference" | "worse" | "identity" | "not_measurable",
        "skill_identity": the identity variant skill is measured from, or null (the effect has none),
        "skill_reason": why the skill is not measurable, or null; skill is no verdict by itself (no pass, no
            fail) unless a bound of kind "quality" is set on it (min_skill, min_skill.METRIC),
        "origin": where the variant comes from: "identity" (doing nothing), "paper", "paper_fix" (the paper's
            proposed fix), "fxval" (fxval's addition) or "" (not stated: a user's),
        "thresholds": {"max_relmse": bound, ...}: the bounds that apply, by name,
        "bounds": [{"name", "value", "kind": "accuracy" | "regression" | "quality", "source": "effect default" |
                    "approved file" | "project" | "command line" | "marker" | "given", "where": file or
                    table, "approved": the approved value of a baseline's bound, or null}],
        "checks": [{"metric", "name", "value", "bound", "op": "<=" | ">=", "noise_floor", "kind", "source",
                    "where", "approved", "outcome": "pass" | "fail" | "improved", "margin": distance to the
                    bound, positive inside}]: each bound judged (fxval.judge); empty for an error case,
        "failures": ["relmse = 0.00021 > max_relmse = 0.0001, noise floor 1.9e-06", ...]: the failed
            checks as readable lines (made from "checks"),
        "status": "pass" | "fail" | "unjudged" | "error": "unjudged" when no bound applies to the case (a
            user's variant or scene with no thresholds and no approved baseline: never a pass); "error"
            when the case could not be computed (a render with NaN or Inf pixels, a mask that selects no
            pixels, a figure that cannot be measured, an exception inside the case); its metrics, noise
            floor and figures are then empty or partial,
        "error": why the case could not be computed (one line), or null,
        "approval_note": why an approval of the case does not apply (it was approved on another version
            of its scene: the leaves of what the case reads that changed since), or null,
        "passed": bool, true exactly when status is "pass",
        "figures": {name: number},
        "not_measurable": {name: reason}: figures the effect could not measure on this case (their
            bounds are not applied; a check of such a bound has outcome "not_measurable"),
        "timings": {"realtime_ms": {pass: ms, ..., "total": ms}: the variant's own passes, "shared":
                        [keys of "shared_passes"]: the realtime products it read (absent: none),
                    "realtime_cached": bool,
                    "realtime_measured_at": ISO 8601 UTC time the ms were measured (a cached frame's are
                        its render's, not this run's; null for a cache entry older than this field),
                    "reference_s": s, "reference_spp": n, "reference_cached": bool,
                    "plots_cached": bool, "plots_measured_at": time (an effect with plots only: a plot
                        may show ms, as fur's shell-count sweep does; cached, they are from that time)},
        "exposure": display exposure in stops, of the metrics and the viewer,
        "command": the command line that reproduces this case alone,
        "images": {"reference_view", "realtime_view", "error_view", "mask_view": the viewer's data (RGBE
                       and 8-bit grey in lossless WebP, or half floats in earlier reports; see
                       fxval.viewdata), "plot_NAME": an effect's plots, "thumbnail": a small picture of the
                       FLIP map (each pixel the largest error of its block), and with --exr only (or a
                       pytest session's error maps) "error": the FLIP map as a PNG in false colour with
                       its scale, and the obtained images as files, for CI artefacts:
                       "reference", "realtime": float32 EXRs of both sides (the reference's in
                       references/, shared by the cases that compare with it, as is its "reference_png"),
                       "error_exr": the FLIP map as a float32 EXR (channel Y), "realtime_png",
                       "reference_png": both sides' display values (fxval.compare.tonemap); reports of
                       schema 5 before it had half-float EXRs and both PNGs without --exr too
                   }  (paths relative to results.json; an error case has those it got to)
      }]
    }

Every schema_version is read back (``fxval diff``, ``fxval run --compare-to``) through one validating
reader, :mod:`fxval.resultsfile`.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path

SCHEMA_VERSION = 5
STATUSES = ("pass", "fail", "unjudged", "error")


@dataclass
class CaseResult:
    effect: str
    variant: str
    scene: str
    mode: str
    resolution: tuple[int, int]
    quality: str
    params: dict
    mask: str | None
    mask_fraction: float
    metrics: dict[str, float]
    noise_floor: dict[str, float]
    thresholds: dict[str, float]
    failures: list[str]
    passed: bool
    figures: dict[str, float] = field(default_factory=dict)
    timings: dict = field(default_factory=dict)
    images: dict[str, str] = field(default_factory=dict)
    # The parameters given on top of the variant's defaults (a sweep's grid point), as "name=value,...".
    overrides: str = ""
    # Display exposure (stops) of the metrics and the viewer's starting exposure.
    exposure: float = 0.0
    # The variant's options (typed switches such as fur's fins; fxval.effects.Option), by name.
    options: dict = field(default_factory=dict)
    # The command line that reproduces this case alone.
    command: str = ""
    # "pass", "fail", "unjudged" (no bound applies) or "error" (the case could not be computed; ``error``
    # says why). "error" and "unjudged" are kept as given, and never pass; otherwise the status follows
    # ``passed``.
    status: str | None = None
    error: str | None = None
    # The bounds behind ``thresholds``, with their kind and source (fxval.judge.Bound). ``thresholds`` is
    # their view by name, and wins where the two disagree (a test may judge a case by other thresholds
    # with dataclasses.replace): a bound whose name and value it does not hold is dropped, and a name it
    # holds that no bound has becomes a bound of source "given".
    # Folder the image paths are relative to (where results.json lives); not written to results.json.
    root: str | None = field(default=None, repr=False, compare=False)
    bounds: list = field(default_factory=list)
    # Figures the effect could not measure on this case, name -> reason (their bounds are not applied).
    not_measurable: dict = field(default_factory=dict)
    # The realtime products the case read, key -> fxval.effects.shared_product_entry (their passes' ms):
    # not written with the case, but once per run in results.json's "shared_passes".
    shared_passes: dict = field(default_factory=dict, repr=False)
    # Why an approval of this case does not apply: it was approved on another version of its scene, and
    # what the case reads of it changed (fxval.approved.ApprovedFile.note); None otherwise.
    approval_note: str | None = None
    # Skill per metric against the effect's identity variant (fxval.skill): 1 - error / doing nothing's
    # error, NaN where not measurable; the noise floor's error over doing nothing's, per metric; the grade
    # ("better", "mixed", "no_difference", "worse", "identity", "not_measurable"); the identity variant
    # it is measured from; why it is not measurable (None where it is). Never a verdict.
    skill: dict = field(default_factory=dict)
    # Where the variant comes from (fxval.effects.ORIGINS: "identity", "paper", "paper_fix", "fxval", "").
    origin: str = ""
    skill_noise_share: dict = field(default_factory=dict)
    skill_grade: str | None = None
    skill_identity: str | None = None
    skill_reason: str | None = None

    def __post_init__(self):
        from fxval.judge import Bound

        if self.status is not None and self.status not in STATUSES:
            raise ValueError(f"case status '{self.status}': expected one of {', '.join(STATUSES)}")
        bounds = [b if isinstance(b, Bound) else Bound(**b) for b in self.bounds or []]
        if not self.thresholds and bounds:
            self.thresholds = {b.name: b.value for b in bounds}
        thresholds = dict(self.thresholds or {})
        kept = [b for b in bounds if b.name in thresholds and b.value == thresholds[b.name]]
        named = {b.name for b in kept}
        self.bounds = kept + [Bound(n, float(v)) for n, v in thresholds.items() if n not in named]
        if self.status in ("error", "unjudged"):
            self.passed = False
            if self.status == "unjudged":
                self.error = None
        else:
            self.status = "pass" if self.passed else "fail"
            self.error = None

    @property
    def verdict(self):
        """Its bounds judged now (:func:`fxval.judge.judge`); a metric that is missing or NaN (as in a case
        that could not be computed) fails every bound on it."""
        from fxval.judge import judge

        return judge(self.metrics, self.figures, self.noise_floor, self.bounds, not_measurable=self.not_measurable,
                     skill=self.skill, skill_reason=self.skill_reason)

    @property
    def checks(self) -> list:
        """Each bound judged now; empty for a case that could not be computed."""
        return [] if self.status == "error" else self.verdict.checks

    def judged_by(self, bounds: list) -> "CaseResult":
        """This case judged by ``bounds`` (:class:`fxval.judge.Bound`) instead of its own: ``status``,
        ``passed`` and ``failures`` follow the new verdict (an error case stays an error)."""
        judged = dataclasses.replace(self, thresholds={b.name: b.value for b in bounds}, bounds=list(bounds))
        if self.status == "error":
            return judged
        return dataclasses.replace(judged, **verdict_fields(judged.verdict))

    @property
    def case_id(self) -> str:
        base = f"{self.effect}-{self.variant}-{self.scene}-{self.mode}"
        return f"{base}-{self.overrides}" if self.overrides else base


def verdict_fields(verdict) -> dict:
    """The fields of a :class:`CaseResult` that a :class:`fxval.judge.Verdict` decides."""
    return {"failures": [c.line() for c in verdict.failures], "passed": verdict.status == "pass",
            "status": "unjudged" if verdict.status == "unjudged" else None}


@dataclass
class RunResult:
    environment: dict
    cases: list[CaseResult]
    command: str = ""
    stages_s: dict[str, float] = field(default_factory=dict)  # wall time per stage of the run
    sweep: dict | None = None  # {"effect", "variant", "params": {name: [values]}, "charts": [paths]}

    @property
    def passed(self) -> bool:
        return all(c.passed for c in self.cases)

    def with_status(self, status: str) -> list[CaseResult]:
        return [c for c in self.cases if c.status == status]

    unjudged = property(lambda self: self.with_status("unjudged"), doc="The cases no bound applies to (never a pass).")
    errors = property(lambda self: self.with_status("error"), doc="The cases that could not be computed.")

    def shared_passes(self) -> list[dict]:
        """Each render of a realtime product that the cases read, once, in the order the cases first read
        them: its :func:`fxval.effects.shared_product_entry` with its ``key`` and the ids of the cases that
        read it (a product rendered again, as on each worker of a farm, is reported as first timed)."""
        by_key: dict[str, dict] = {}
        for case in self.cases:
            for key, entry in (case.shared_passes or {}).items():
                found = by_key.setdefault(key, {"key": key, **entry, "cases": []})
                found["cases"].append(case.case_id)
        return list(by_key.values())

    def to_json(self) -> dict:
        not_written = ("root", "shared_passes")  # where results.json lives; the products, once, at the top
        return json_safe({
            "schema_version": SCHEMA_VERSION,
            "command": self.command,
            "environment": self.environment,
            "stages_s": self.stages_s,
            **({"sweep": self.sweep} if self.sweep else {}),
            "shared_passes": self.shared_passes(),
            "cases": [{**{k: v for k, v in asdict(c).items() if k not in not_written},
                       "checks": [asdict(k) for k in c.checks]} for c in self.cases],
        })


def json_safe(obj):
    """``obj`` for strict JSON, which has no inf/nan: such values (PSNR of identical images, anywhere else
    too) become None (null); numpy scalars become Python numbers."""
    if isinstance(obj, bool) or obj is None or isinstance(obj, (int, str)):
        return obj
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    try:  # numpy scalars and the like
        import numpy as np

        if isinstance(obj, np.bool_):
            return bool(obj)
        if isinstance(obj, np.integer):
            return int(obj)
        if isinstance(obj, np.floating):
            return json_safe(float(obj))
    except ImportError:  # pragma: no cover
        pass
    return obj


def strict_json_dumps(obj, **kwargs) -> str:
    """``json.dumps`` with every non-finite number as null: never a NaN or Infinity token."""
    return json.dumps(json_safe(obj), allow_nan=False, **kwargs)


def write_results(path: Path, run: RunResult) -> None:
    from fxval.files import atomic_write_bytes

    atomic_write_bytes(path, strict_json_dumps(run.to_json(), indent=2).encode())
