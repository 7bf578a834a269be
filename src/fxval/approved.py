"""Approved baselines of metrics: regression bounds per case, approved on the user's own scenes.

``fxval approve --metrics`` (and ``pytest --fxval-approve`` for ``fxval_case`` tests) records, for each
case, its metrics and figures with their noise floors in ``approved-metrics.json`` in the baselines
folder (``--baselines DIR``, else ``[tool.fxval] baselines``, else ``./baselines``): a small JSON file,
sorted and indented so that it diffs well, which the user commits. A case is keyed by effect, variant,
parameters (those given on top of the variant's defaults), scene (its name, and the digest of the parts
of it the case reads: :func:`case_scene_digest`), mode, resolution, quality and the GL renderer class (the
renderer's name without its version in brackets, e.g. ``llvmpipe``): a case on another scene, renderer or
resolution has no baseline until approved. An edit of the scene that the case cannot see (a light, for
ambient occlusion on the reference's inputs; the description, for any case) keeps its approval; one that it
can see leaves the case without one, and :meth:`ApprovedFile.note` names the leaves of the scene that
changed since it was approved (the file keeps each approved scene's leaf digests, ``scenes``).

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
from fxval.scene.parts import changed_leaves, part_digests, read_digest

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
    """The key of ``case``'s approval; ``scene_digest``: :func:`case_scene_digest`."""
    return _key(case.effect, case.variant, case.params, f"{scene_name}@{str(scene_digest)[:16]}", case.mode,
                case.resolution, case.quality, gl_class)


def _key(effect, variant, params, scene, mode, resolution, quality, gl_class) -> str:
    w, h = resolution
    given = ",".join(f"{k}={v:g}" for k, v in params) or "defaults"
    return f"{effect}/{variant}/{given}/{scene}/{mode}/{w}x{h}/{quality}/{gl_class}"


def case_scene_reads(case) -> tuple[str, ...]:
    """The parts of the scene ``case``'s images depend on (:meth:`fxval.effects.Effect.reads_of_scene`)."""
    from fxval.effects import effect

    return effect(case.effect).reads_of_scene(case.mode)


def case_scene_digest(case, geometry) -> str:
    """The digest of what ``case`` reads of ``geometry``'s scene (:mod:`fxval.scene.parts`)."""
    return read_digest(part_digests(geometry), case_scene_reads(case))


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
        self.scenes: dict[str, dict] = {}  # geometry digest -> leaf digests of an approved scene
        self._gl_class: str | None = None
        if self.path.is_symlink() or (self.path.exists() and not self.path.is_file()):
            raise InputError(f"{self.option} {self.folder}: {FILE_NAME} is a link or not a file, so not a file of "
                             "approved metrics fxval wrote; move it away or give another folder")
        if self.path.exists():
            self.cases, self.scenes = self._read()

    def _read(self) -> tuple[dict, dict]:
        try:
            doc = json.loads(self.path.read_text(encoding="utf-8"))
        except (OSError, ValueError) as err:
            raise InputError(f"{self.option} {self.folder}: cannot read approved metrics from {FILE_NAME} "
                             f"({' '.join(str(err).split())}); move it away or give another folder") from None
        if not (isinstance(doc, dict) and doc.get("format") == FORMAT and isinstance(doc.get("cases"), dict)):
            raise InputError(f"{self.option} {self.folder}: {FILE_NAME} is not a file of approved metrics fxval "
                             f"wrote (format {FORMAT}); move it away or give another folder")
        scenes = doc.get("scenes", {})
        if not isinstance(scenes, dict):
            raise InputError(f"{self.option} {self.folder}: {FILE_NAME}: 'scenes' is not a table of scenes; "
                             "move the file away or give another folder")
        return doc["cases"], scenes

    def gl_class(self) -> str:
        if self._gl_class is None:
            self._gl_class = current_renderer_class()
        return self._gl_class

    def entry(self, case, geometry) -> dict | None:
        """``case``'s approval on ``geometry`` (its scene as the run baked it), or None. An approval keyed
        by the digest of the whole scene (as fxval wrote them before it kept what a case reads) holds for
        that very scene still."""
        found = self.cases.get(self.key(case, geometry))
        if found is None:
            found = self.cases.get(case_key(case, geometry.scene.name, geometry.digest, self.gl_class()))
        return found

    def key(self, case, geometry) -> str:
        return case_key(case, geometry.scene.name, case_scene_digest(case, geometry), self.gl_class())

    def bounds(self, case, geometry) -> list:
        """The regression bounds of ``case``'s approved baseline on ``geometry``; none when it has none."""
        from fxval.judge import Bound

        if not self.cases or geometry is None:
            return []
        entry = self.entry(case, geometry)
        if entry is None:
            return []
        where = f"{self.path} [{next(k for k, e in self.cases.items() if e is entry)}]"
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

    def note(self, case, geometry) -> str | None:
        """Why ``case`` has no approval on ``geometry`` although one of it exists: it was approved on
        another version of the scene, and which leaves of the parts it reads changed since; None where it
        has an approval, or none on any version of its scene."""
        if not self.cases or geometry is None or self.entry(case, geometry) is not None:
            return None
        name = geometry.scene.name
        identity = _key(case.effect, case.variant, sorted((str(k), float(v)) for k, v in case.params), name,
                        case.mode, case.resolution, case.quality, self.gl_class())
        earlier = [e for e in self.cases.values() if _entry_identity(e) == identity]
        if not earlier:
            return None
        last = max(earlier, key=lambda e: str(e.get("approved_at", "")))
        before = self.scenes.get(str(last.get("scene_digest")))
        again = (f"approve it again to judge it (fxval approve --metrics {case.effect} {case.variant} "
                 f"--scene {case.scene})")
        if before is None:
            return (f"approved on another version of scene '{name}' ({self.path} does not say what it was); "
                    f"{again}")
        reads = case_scene_reads(case)
        changed = changed_leaves(before, part_digests(geometry), reads)
        if not changed:
            return (f"approved on scene '{name}' when the case read other parts of it "
                    f"({', '.join(last.get('scene_reads') or ['?'])}; now {', '.join(reads)}); {again}")
        shown = ", ".join(changed[:6]) + (f" and {len(changed) - 6} more" if len(changed) > 6 else "")
        return (f"approved on an earlier version of scene '{name}': what this case reads of it changed "
                f"({shown}) since {last.get('approved_at', '?')}; {again}")

    def record(self, case, geometry, result) -> str:
        """Approve ``result`` (a computed CaseResult of ``case`` on ``geometry``); returns its key. Written
        by :meth:`save`."""
        from fxval import __version__

        key = self.key(case, geometry)
        w, h = case.resolution
        self.scenes[geometry.digest] = dict(part_digests(geometry))
        self.cases[key] = {
            "effect": case.effect, "variant": case.variant, "params": dict(case.params),
            "scene": geometry.scene.name, "scene_digest": geometry.digest,
            "scene_reads": list(case_scene_reads(case)), "scene_reads_digest": case_scene_digest(case, geometry),
            "mode": case.mode, "resolution": [w, h], "quality": case.quality, "gl_renderer_class": self.gl_class(),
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
        kept = {str(e.get("scene_digest")) for e in self.cases.values()}
        doc = {"format": FORMAT, "about": "approved metrics of fxval cases (fxval approve --metrics); "
               "see fxval.approved for the tolerance", "cases": self.cases,
               "scenes": {d: leaves for d, leaves in self.scenes.items() if d in kept}}
        atomic_write_bytes(self.path, (strict_json_dumps(doc, indent=2, sort_keys=True) + "\n").encode())
        return self.path


def _entry_identity(entry: dict) -> str | None:
    """An approval's key without its scene digest (what a case approved on another scene version shares)."""
    try:
        params = sorted((str(k), float(v)) for k, v in (entry.get("params") or {}).items())
        return _key(entry["effect"], entry["variant"], params, entry["scene"], entry["mode"],
                    tuple(entry["resolution"]), entry["quality"], entry["gl_renderer_class"])
    except (KeyError, TypeError, ValueError):
        return None


def folder_for(option: str | None, project) -> Path:
    """The baselines folder: the option, else ``[tool.fxval] baselines``, else ./baselines."""
    if option:
        return Path(option)
    if project is not None and project.baselines is not None:
        return Path(project.baselines)
    return Path("baselines")
