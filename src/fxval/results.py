"""Typed results of a validation run, and ``results.json``, the contract that CI scripts read.

``results.json`` (schema_version 2; 1 had PNG previews and always-written EXRs in "images")::

    {
      "schema_version": 2,
      "command": the command line that reproduces the run,
      "stages_s": {"reference", "realtime", "metrics", "report"}: wall seconds per stage,
      "sweep": {"effect", "variant", "params": {name: [values]}, "charts": [paths]}  (fxval sweep only),
      "environment": {"gl_renderer", "gl_vendor", "gl_version", "realtime_timing", "mitsuba_variant",
                      "mitsuba_version", "drjit_version", "libllvm", "fxval_version", "python", "machine"},
          realtime_timing: "timer_query" (GPU time) or "wall_clock" (a software rasterizer, whose timer
          queries miss its deferred work; each pass is then timed to its finish),
      "cases": [{
        "effect", "variant", "scene", "mode": "end_to_end" | "isolated", "resolution": [w, h],
        "quality": "draft" | "final",
        "params": {name: value},
        "mask": name or null, "mask_fraction": fraction of pixels counted,
        "metrics": {"ssim", "psnr", "rmse", "relmse", "flip"},
        "noise_floor": {same keys: the metrics between two references with independent seeds},
        "thresholds": {"max_relmse": bound, ...},
        "failures": ["relmse 2.1e-4 > max_relmse 1e-4", ...],
        "passed": bool,
        "figures": {name: number},
        "timings": {"realtime_ms": {pass: ms, ..., "total": ms}, "realtime_cached": bool,
                    "reference_s": s, "reference_spp": n, "reference_cached": bool},
        "exposure": display exposure in stops, of the metrics and the viewer,
        "command": the command line that reproduces this case alone,
        "images": {"reference_view", "realtime_view", "error_view", "mask_view": the viewer's HDR data
                       (see fxval.viewdata), "error": the FLIP map as a PNG, "plot_NAME": an effect's plots,
                   "reference", "realtime": float32 EXRs, with --exr only}  (paths relative to results.json)
      }]
    }
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path

SCHEMA_VERSION = 2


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
    # The command line that reproduces this case alone.
    command: str = ""
    # Folder the image paths are relative to (where results.json lives); not written to results.json.
    root: str | None = field(default=None, repr=False, compare=False)

    @property
    def case_id(self) -> str:
        base = f"{self.effect}-{self.variant}-{self.scene}-{self.mode}"
        return f"{base}-{self.overrides}" if self.overrides else base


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

    def to_json(self) -> dict:
        return {
            "schema_version": SCHEMA_VERSION,
            "command": self.command,
            "environment": self.environment,
            "stages_s": self.stages_s,
            **({"sweep": self.sweep} if self.sweep else {}),
            "cases": [_finite({k: v for k, v in asdict(c).items() if k != "root"}) for c in self.cases],
        }


def _finite(obj):
    """JSON has no inf/nan: PSNR of identical images is written as null."""
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    return obj


def write_results(path: Path, run: RunResult) -> None:
    from fxval.cache import atomic_write_bytes

    atomic_write_bytes(path, json.dumps(run.to_json(), indent=2).encode())


def evaluate_thresholds(metrics: dict[str, float], figures: dict[str, float], thresholds: dict[str, float]):
    """The failures of ``thresholds`` ('max_relmse': bound, ...) as readable lines; empty when all pass."""
    from fxval.effects import parse_threshold

    failures = []
    for name, bound in thresholds.items():
        key, kind = parse_threshold(name)
        value = figures.get(key.split(".", 1)[1]) if key.startswith("figures.") else metrics.get(key)
        if value is None or (isinstance(value, float) and math.isnan(value)):
            failures.append(f"{key} is missing, bound {name} {bound:g}")
            continue
        bad = value > bound if kind == "max" else value < bound
        if bad:
            op = ">" if kind == "max" else "<"
            failures.append(f"{key} {value:.4g} {op} {name} {bound:g}")
    return failures
