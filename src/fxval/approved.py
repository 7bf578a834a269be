"""Approved baselines of metrics: regression bounds per case, approved on the user's own scenes.

``fxval approve --metrics`` (and ``pytest --fxval-approve`` for ``fxval_case`` tests) records, for each
case, its metrics and figures with their noise floors in ``approved-metrics.json`` in the baselines
folder (``--baselines DIR``, else ``[tool.fxval] baselines``, else ``./baselines``): a small JSON file,
sorted and indented so that it diffs well, which the user commits. A case is keyed by effect, variant,
parameters (those given on top of the variant's defaults), scene (name and geometry digest), mode,
resolution, quality and the GL renderer class (the renderer's name without its version in brackets,
e.g. ``llvmpipe``): a case on another scene, renderer or resolution has no baseline until approved.

Later runs judge each approved value ``a`` by a regression bound (kind "regression", source
"approved file") with the tolerance::

    tol = K * noise + M * |a|              for relmse, rmse, flip: K = 2, M = 0.05, noise = the metric's
                                           noise floor (the metric between two independent references)
    tol = K * (1 - s) + M * (1 - a)        for SSIM, s its noise floor: both terms on the dissimilarity
                                           1 - SSIM, as the other metrics' are on an error (5% of an
                                           SSIM of 0.99 is 0.0005, not 0.05)
    tol = M * |a| + A                      for the figures: A = 0.001 (they have no noise floor)

    relmse, rmse, flip <= a + tol;   ssim >= a - tol;   a - tol <= figure <= a + tol

Worse fails and names the approved value; a metric better than ``a`` by more than ``tol`` is reported as
improved, with the command to approve it again. PSNR is not judged (it is RMSE in decibels).
"""

from __future__ import annotations

import json
import re
from datetime import datetime, timezone
from pathlib import Path

from fxval.errors import InputError

FILE_NAME = "approved-metrics.json"
FORMAT = 1
K_NOISE, MARGIN, FIGURE_ABS = 2.0, 0.05, 1e-3
JUDGED = {"relmse": "max", "rmse": "max", "flip": "max", "ssim": "min"}


def renderer_class(renderer: str) -> str:
    """'llvmpipe (LLVM 15.0.6, 256 bits)' -> 'llvmpipe': the renderer without its version."""
    return re.sub(r"\s*\([^)]*\)", "", str(renderer)).strip() or str(renderer)


def current_renderer_class() -> str:
    from fxval.gl import renderer_info

    return renderer_class(renderer_info()["gl_renderer"])


def case_key(case, scene_name: str, scene_digest: str, gl_class: str) -> str:
    w, h = case.resolution
    params = ",".join(f"{k}={v:g}" for k, v in case.params) or "defaults"
    return (f"{case.effect}/{case.variant}/{params}/{scene_name}@{str(scene_digest)[:16]}/{case.mode}/"
            f"{w}x{h}/{case.quality}/{gl_class}")


def tolerance(metric: str, approved: float, noise: float | None) -> float:
    """The tolerance of an approved value (see the module docstring)."""
    if metric.startswith("figures."):
        return MARGIN * abs(approved) + FIGURE_ABS
    if metric == "ssim":  # a similarity: its error is the dissimilarity 1 - SSIM
        noise, approved = (None if noise is None else 1.0 - noise), 1.0 - approved
    return K_NOISE * max(0.0 if noise is None else noise, 0.0) + MARGIN * abs(approved)


class ApprovedFile:
    """``approved-metrics.json`` of one baselines folder (it need not exist yet)."""

    def __init__(self, folder: Path, option: str = "--baselines"):
        self.folder = Path(folder)
        self.option = option  # what names the folder in a message
        self.path = self.folder / FILE_NAME
        self.cases: dict[str, dict] = {}
        self._gl_class: str | None = None
        if self.path.is_symlink() or (self.path.exists() and not self.path.is_file()):
            raise InputError(f"{self.option} {self.folder}: {FILE_NAME} is a link or not a file, so not a file of "
                             "approved metrics fxval wrote; move it away or give another folder")
        if self.path.exists():
            self.cases = self._read()

    def _read(self) -> dict:
        try:
            doc = json.loads(self.path.read_text(encoding="utf-8"))
        except (OSError, ValueError) as err:
            raise InputError(f"{self.option} {self.folder}: cannot read approved metrics from {FILE_NAME} "
                             f"({' '.join(str(err).split())}); move it away or give another folder") from None
        if not (isinstance(doc, dict) and doc.get("format") == FORMAT and isinstance(doc.get("cases"), dict)):
            raise InputError(f"{self.option} {self.folder}: {FILE_NAME} is not a file of approved metrics fxval "
                             f"wrote (format {FORMAT}); move it away or give another folder")
        return doc["cases"]

    def gl_class(self) -> str:
        if self._gl_class is None:
            self._gl_class = current_renderer_class()
        return self._gl_class

    def entry(self, case, scene_name: str, scene_digest: str) -> dict | None:
        return self.cases.get(case_key(case, scene_name, scene_digest, self.gl_class()))

    def bounds(self, case, scene_digest: str | None, scene_name: str | None = None) -> list:
        """The regression bounds of ``case``'s approved baseline; none when it has none."""
        from fxval.judge import Bound

        if not self.cases or scene_digest is None:
            return []
        name = scene_name if scene_name is not None else _scene_name(case)
        entry = self.entry(case, name, scene_digest)
        if entry is None:
            return []
        where = f"{self.path} [{case_key(case, name, scene_digest, self.gl_class())}]"
        out = []
        for metric, kind in JUDGED.items():
            rec = entry.get("metrics", {}).get(metric)
            if not rec or rec.get("value") is None:
                continue
            a = float(rec["value"])
            tol = tolerance(metric, a, rec.get("noise_floor"))
            out.append(Bound(f"{kind}_{metric}", a + tol if kind == "max" else a - tol, source="approved file",
                             where=where, approved=a))
        for figure, a in sorted(entry.get("figures", {}).items()):
            if a is None:
                continue
            tol = tolerance(f"figures.{figure}", float(a), None)
            out += [Bound(f"min_figures.{figure}", float(a) - tol, source="approved file", where=where, approved=a),
                    Bound(f"max_figures.{figure}", float(a) + tol, source="approved file", where=where, approved=a)]
        return out

    def record(self, case, scene_name: str, scene_digest: str, result) -> str:
        """Approve ``result`` (a computed CaseResult of ``case``); returns its key. Written by :meth:`save`."""
        from fxval import __version__

        key = case_key(case, scene_name, scene_digest, self.gl_class())
        w, h = case.resolution
        self.cases[key] = {
            "effect": case.effect, "variant": case.variant, "params": dict(case.params),
            "scene": scene_name, "scene_digest": scene_digest, "mode": case.mode, "resolution": [w, h],
            "quality": case.quality, "gl_renderer_class": self.gl_class(),
            "metrics": {m: {"value": result.metrics.get(m), "noise_floor": result.noise_floor.get(m)}
                        for m in JUDGED},
            "figures": dict(sorted(result.figures.items())),
            "fxval_version": __version__,
            "approved_at": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        }
        return key

    def check_writable(self) -> None:
        """Raise :class:`InputError` unless :meth:`save` can write: the file is fxval's (checked when read)
        or new, and the folder is writable or can be made (:func:`fxval.outdir.check_writable_folder`);
        called before anything renders, so that no approval is lost to an unwritable place."""
        from fxval.outdir import check_writable_folder

        if self.path.is_symlink() or (self.path.exists() and not self.path.is_file()):
            raise InputError(f"{self.option} {self.folder}: {FILE_NAME} is not a file of approved metrics")
        check_writable_folder(self.folder, option=self.option)

    def save(self) -> Path:
        from fxval.files import atomic_write_bytes
        from fxval.results import strict_json_dumps

        self.check_writable()
        if self.path.exists():
            self._read()  # still a file of fxval's: nothing of the user's is replaced
        self.folder.mkdir(parents=True, exist_ok=True)
        doc = {"format": FORMAT, "about": "approved metrics of fxval cases (fxval approve --metrics); "
               "see fxval.approved for the tolerance", "cases": self.cases}
        atomic_write_bytes(self.path, (strict_json_dumps(doc, indent=2, sort_keys=True) + "\n").encode())
        return self.path


def _scene_name(case) -> str:
    from fxval.scene import load_scene

    return load_scene(case.scene).name


def folder_for(option: str | None, project) -> Path:
    """The baselines folder: the option, else ``[tool.fxval] baselines``, else ./baselines."""
    if option:
        return Path(option)
    if project is not None and project.baselines is not None:
        return Path(project.baselines)
    return Path("baselines")
