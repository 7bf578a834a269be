"""Run to run: what moved between two runs (``fxval diff OLD NEW``), as typed results.

Each of OLD and NEW is a ``results.json`` (:mod:`fxval.results`), a report folder holding one, a
:class:`fxval.results.RunResult` or its ``to_json()`` dict. Cases are matched by :func:`case_key`
(effect, variant, scene, mode, resolution, quality and the parameters given on top of the variant's
defaults), so one case at two resolutions is two cases.

A metric **moved** when ``|new - old|`` exceeds the tolerance an approved baseline of ``old`` would allow
(:func:`fxval.approved.tolerance`: twice its noise floor, the larger of the two runs', plus 5%; a figure
5% + 0.001). So NEW is "worse" on a metric exactly where approving OLD would make NEW fail. Which way is
better is the metric's own direction (relMSE, RMSE, FLIP: lower; SSIM: higher); a figure's comes from its
bounds in the case (``max_figures.X`` only: lower is better, ``min_`` only: higher, both: further
inside), and a figure with no bound is reported as "changed", neither better nor worse. A value that
is lost (None: not measured, NaN) is worse, one that appears is better.

Skill against doing nothing (:mod:`fxval.skill`) is reported apart, as :class:`SkillMove`: a metric's skill
moved when it changed by more than its noise share (the larger of the two runs'; any change where neither
run has one), or was lost or appeared; and a grade that changed. Skill answers "how good is it", not "did
it change": its moves are listed, and never make the exit status 1 by themselves (a metric that moved for
the worse still does).

Anything that got worse, fail closed: a move for the worse; a status that falls (pass > fail, unjudged >
error, and any other change between statuses that are not a pass); a case removed from NEW (a case no
longer run is no pass); a case added in NEW that does not pass. ``fxval diff`` exits 1 then, else 0;
2 on bad input (a path that is not a results.json of fxval, one line).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from fxval.approved import JUDGED, tolerance
from fxval.errors import shown_name
from fxval.questions import answers
from fxval.resultsfile import check_results, read_results, results_file
from fxval.skill import describe, no_better, skill_names

__all__ = ["MetricMove", "SkillMove", "CaseDiff", "RunDiff", "diff_runs", "case_key", "load_run", "add_parser",
           "cmd_diff"]

# A status's rank: a change to a lower one is worse; a change between two different statuses of one
# rank (fail and unjudged) is worse too, since neither is a pass.
STATUS_RANK = {"pass": 2, "fail": 1, "unjudged": 1, "error": 0}
DIRECTIONS = ("better", "worse", "changed")
SHOWN_LIMIT = 300  # characters of a case name or value diff prints: a longer one is cut, with its length


@dataclass(frozen=True)
class MetricMove:
    """One metric (or ``figures.NAME``) of one case that moved beyond its tolerance from OLD to NEW."""

    case_id: str  # the case's key (:func:`case_key`)
    metric: str  # 'relmse', 'ssim', 'figures.energy_ratio', ...
    old: float | None  # None: not measured in that run
    new: float | None
    noise_floor: float | None  # the larger of the two runs' noise floors of this metric; None for figures
    tolerance: float  # how far it may move and still count as unchanged
    direction: str  # 'better', 'worse' or 'changed' (a figure with no bound: no direction)

    @property
    def delta(self) -> float | None:
        return None if self.old is None or self.new is None else self.new - self.old

    def line(self) -> str:
        """'flip 0.256 -> 0.301 (+0.045; tolerance 0.0168, noise floor 0.002)'."""
        def text(v):
            return "none" if v is None else f"{v:.4g}"

        delta = "" if self.delta is None else f"{self.delta:+.3g}; "
        floor = "" if self.noise_floor is None else f", noise floor {self.noise_floor:.3g}"
        return f"{self.metric} {text(self.old)} -> {text(self.new)} ({delta}tolerance {self.tolerance:.3g}{floor})"


@dataclass(frozen=True)
class SkillMove:
    """One metric's skill of one case that moved beyond its noise share from OLD to NEW (see the module)."""

    metric: str
    old: float | None  # None: not measured
    new: float | None
    noise_share: float | None  # the larger of the two runs' noise shares; None where neither has one

    @property
    def direction(self) -> str:
        if self.old is None or self.new is None:
            return "worse" if self.new is None else "better"
        return "better" if self.new > self.old else "worse"

    def line(self) -> str:
        def text(v):
            return "not measurable" if v is None else f"{v:.3f}"

        share = "none" if self.noise_share is None else f"{self.noise_share:.3g}"
        return f"skill {self.metric} {text(self.old)} -> {text(self.new)} (noise share {share})"


@dataclass(frozen=True)
class CaseDiff:
    """One case of either run: added, removed or in both (``kept``), its statuses and its moves."""

    case_id: str
    change: str  # 'added', 'removed' or 'kept'
    old_status: str | None  # None: not in OLD
    new_status: str | None  # None: not in NEW
    moves: tuple[MetricMove, ...] = ()
    old_case: dict | None = field(default=None, repr=False)  # the case as results.json holds it
    new_case: dict | None = field(default=None, repr=False)
    skill_moves: tuple[SkillMove, ...] = ()

    @property
    def grades(self) -> tuple[str | None, str | None]:
        """The case's skill grade in OLD and in NEW (None: not in that run, or written before skill)."""
        return tuple((c or {}).get("skill_grade") for c in (self.old_case, self.new_case))

    @property
    def skill_changed(self) -> bool:
        old, new = self.grades
        return self.change == "kept" and (bool(self.skill_moves) or old != new)

    @property
    def status_changed(self) -> bool:
        return self.change == "kept" and self.old_status != self.new_status

    @property
    def worse(self) -> bool:
        """Anything of this case got worse (see the module docstring)."""
        if self.change == "removed":
            return True
        if self.change == "added":
            return self.new_status != "pass"
        if self.status_changed and self.new_status != "pass":
            old, new = STATUS_RANK.get(self.old_status, -1), STATUS_RANK.get(self.new_status, -1)
            return new <= old
        return any(m.direction == "worse" for m in self.moves)

    @property
    def better(self) -> bool:
        """Something got better and nothing worse."""
        if self.worse:
            return False
        return (self.status_changed and self.new_status == "pass") or any(m.direction == "better" for m in self.moves)

    @property
    def changed(self) -> bool:
        """Anything to report: added, removed, a status changed, a metric or a skill moved."""
        return self.change != "kept" or self.status_changed or bool(self.moves) or self.skill_changed


@dataclass(frozen=True)
class RunDiff:
    """Every case of OLD and NEW by :func:`case_key` (unchanged ones too), and what differs."""

    old: str  # where OLD came from (a path, or "(this run)")
    new: str
    by_case: dict[str, CaseDiff]
    environment: dict[str, tuple] = field(default_factory=dict)  # key -> (old, new), where they differ
    old_root: Path | None = None  # the folder OLD's image paths are relative to (None: in memory)
    new_root: Path | None = None
    # Each run's three answers (fxval.questions: accuracy, changes since approved, skill), side by side.
    old_answers: str = ""
    new_answers: str = ""

    def where(self, what: str) -> list[CaseDiff]:
        return [c for c in self.by_case.values() if getattr(c, what)]

    worse = property(lambda self: self.where("worse"), doc="Cases where anything got worse.")
    better = property(lambda self: self.where("better"), doc="Cases that got better, nothing worse.")
    changed = property(lambda self: self.where("changed"), doc="Cases with anything to report.")

    @property
    def got_worse(self) -> bool:
        return bool(self.worse)

    def for_case(self, case) -> CaseDiff | None:
        """The diff of ``case`` (a :class:`fxval.results.CaseResult` or a results.json case), or None."""
        return self.by_case.get(case_key(case))


def _field(case, name: str, default=None):
    return case.get(name, default) if isinstance(case, dict) else getattr(case, name, default)


def case_key(case) -> str:
    """'effect/variant/scene/mode/WxH/quality' (+ '/overrides' of a sweep's grid point) of a
    :class:`fxval.results.CaseResult` or a case of results.json."""
    w, h = _field(case, "resolution")
    key = "/".join(str(_field(case, n)) for n in ("effect", "variant", "scene", "mode")) + f"/{w}x{h}"
    key += f"/{_field(case, 'quality', 'draft')}"
    overrides = _field(case, "overrides", "")
    return f"{key}/{overrides}" if overrides else key


def _number(value) -> float | None:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    return float(value) if math.isfinite(value) else None


def load_run(path) -> dict:
    """The results.json of ``path`` (the file, or a report folder holding it), checked; bad input is one
    :class:`InputError` naming the file and what is wrong (:func:`fxval.resultsfile.read_results`)."""
    return read_results(path)


def _as_run(run) -> tuple[dict, str, Path | None]:
    """(results.json dict, its name, the folder its image paths are relative to)."""
    from fxval.results import RunResult

    if isinstance(run, RunResult):
        return run.to_json(), "(this run)", None
    if isinstance(run, dict):
        return check_results(run, "(given)"), "(given)", None
    path = results_file(Path(run))
    return read_results(path), str(run), path.resolve().parent


def _direction(metric: str, old: float | None, new: float | None, bounds: dict[str, float]) -> str:
    """'better', 'worse' or 'changed' for a move of ``metric`` from ``old`` to ``new``."""
    if old is None or new is None:
        return "worse" if new is None else "better"
    if not metric.startswith("figures."):
        higher = JUDGED[metric] == "min"
        return "better" if (new > old) == higher else "worse"
    low, high = bounds.get(f"min_{metric}"), bounds.get(f"max_{metric}")
    if low is None and high is None:
        return "changed"

    def inside(v: float) -> float:  # the distance to the nearest bound, positive inside
        return min(v - low if low is not None else math.inf, high - v if high is not None else math.inf)

    return "better" if inside(new) > inside(old) else "worse"


def _floor(old: dict, new: dict, metric: str) -> float | None:
    """The larger noise floor of the two runs (SSIM's: the lower similarity, its larger dissimilarity)."""
    floors = [f for f in (_number((c.get("noise_floor") or {}).get(metric)) for c in (old, new)) if f is not None]
    if not floors:
        return None
    return min(floors) if metric == "ssim" else max(floors)


def _bounds_of(case: dict) -> dict[str, float]:
    bounds = {b["name"]: b.get("value") for b in case.get("bounds") or [] if isinstance(b, dict) and "name" in b}
    return {**bounds, **(case.get("thresholds") or {})}


def _moves(key: str, old: dict, new: dict) -> tuple[MetricMove, ...]:
    """The metrics and figures of one case that moved beyond their tolerance."""
    values = [(m, (old.get("metrics") or {}).get(m), (new.get("metrics") or {}).get(m)) for m in JUDGED]
    figures = sorted(set(old.get("figures") or {}) | set(new.get("figures") or {}))
    values += [(f"figures.{f}", (old.get("figures") or {}).get(f), (new.get("figures") or {}).get(f)) for f in figures]
    bounds = {**_bounds_of(old), **_bounds_of(new)}
    moves = []
    for metric, a, b in values:
        a, b = _number(a), _number(b)
        if a is None and b is None:
            continue
        floor = None if metric.startswith("figures.") else _floor(old, new, metric)
        tol = tolerance(metric, a if a is not None else b, floor)
        if a is not None and b is not None and abs(b - a) <= tol:
            continue
        moves.append(MetricMove(key, metric, a, b, floor, tol, _direction(metric, a, b, bounds)))
    return tuple(moves)


def _skill_moves(old: dict, new: dict) -> tuple[SkillMove, ...]:
    """The skills of one case that moved beyond their noise share (see the module docstring)."""
    moves = []
    names = skill_names({**(old.get("skill") or {}), **(new.get("skill") or {})})
    for m in names:
        a, b = (_number((c.get("skill") or {}).get(m)) for c in (old, new))
        if a is None and b is None:
            continue
        shares = [s for s in (_number((c.get("skill_noise_share") or {}).get(m)) for c in (old, new)) if s is not None]
        share = max(shares) if shares else None
        if a is not None and b is not None and (abs(b - a) <= share if share is not None else a == b):
            continue
        moves.append(SkillMove(m, a, b, share))
    return tuple(moves)


def _by_key(doc: dict) -> dict[str, dict]:
    # One case run twice in a session (two tests) is one case: the later entry is kept.
    return {case_key(c): c for c in doc.get("cases", [])}


def _environment_changes(old: dict, new: dict) -> dict[str, tuple]:
    """What differs between the two runs' renderers (their metrics compare less well then)."""
    keys = ("gl_renderer", "realtime_timing", "mitsuba_variant", "mitsuba_version", "drjit_version", "libllvm")
    a, b = old.get("environment") or {}, new.get("environment") or {}
    return {k: (a.get(k), b.get(k)) for k in keys if a.get(k) != b.get(k)}


def diff_runs(old, new) -> RunDiff:
    """What moved from ``old`` to ``new`` (each a results.json path, a report folder, a
    :class:`fxval.results.RunResult` or its ``to_json()`` dict); see the module docstring."""
    (old_doc, old_name, old_root), (new_doc, new_name, new_root) = _as_run(old), _as_run(new)
    before, after = _by_key(old_doc), _by_key(new_doc)
    by_case = {}
    for key in [*before, *(k for k in after if k not in before)]:
        a, b = before.get(key), after.get(key)
        if a is None or b is None:
            change = "added" if a is None else "removed"
            by_case[key] = CaseDiff(key, change, a and a["status"], b and b["status"], (), a, b)
            continue
        by_case[key] = CaseDiff(key, "kept", a["status"], b["status"], _moves(key, a, b), a, b, _skill_moves(a, b))
    return RunDiff(old_name, new_name, by_case, _environment_changes(old_doc, new_doc), old_root, new_root,
                   old_answers=answers(old_doc["cases"]).banner(), new_answers=answers(new_doc["cases"]).banner())


def shown(text) -> str:
    """A name or value of a results.json as diff prints it: control characters (a newline, an ANSI
    escape) escaped, and cut past :data:`SHOWN_LIMIT` characters (the file is untrusted input)."""
    return shown_name(text, SHOWN_LIMIT)


def diff_lines(result: RunDiff) -> list[str]:
    """The readable report of ``result``: one block per changed case, then the counts."""
    lines = [f"fxval diff: {shown(result.old)} -> {shown(result.new)}"]
    for side, banner in (("old", result.old_answers), ("new", result.new_answers)):
        if banner:
            lines.append(f"{side}: {banner}")
    for name, (a, b) in result.environment.items():
        lines.append(f"note: {name} differs: {shown(a)} -> {shown(b)} (metrics may move for that reason alone)")
    for c in result.changed:
        verdict = "worse" if c.worse else "better" if c.better else "changed"
        if c.change != "kept":
            status = c.new_status if c.change == "added" else c.old_status
            lines.append(f"{verdict:7} {shown(c.case_id)}: {c.change} ({status})")
            continue
        status = f": {c.old_status} -> {c.new_status}" if c.status_changed else ""
        lines.append(f"{verdict:7} {shown(c.case_id)}{status}")
        lines += [f"        {m.direction:7} {shown(m.line())}" for m in c.moves]
        lines += _skill_lines(c)
    counts = {k: sum(1 for c in result.by_case.values() if c.change == k) for k in ("added", "removed")}
    lines.append(f"{len(result.worse)} worse, {len(result.better)} better, {counts['added']} added, "
                 f"{counts['removed']} removed, of {len(result.by_case)} cases")
    return lines


def _skill_lines(c: CaseDiff) -> list[str]:
    """A kept case's skill moves and grade change, and the flag of a variant no better than doing nothing."""
    lines = [f"        {m.direction:7} {shown(m.line())}" for m in c.skill_moves]
    old, new = c.grades
    if old != new:
        lines.append(f"        skill   grade {shown(old or 'none')} -> {shown(new or 'none')}")
    if c.skill_changed and no_better(new):
        case = c.new_case or {}
        lines.append(f"        note    {shown(case.get('variant'))} on {shown(case.get('scene'))}: "
                     f"{describe(new, case.get('origin', ''))}")
    return lines


def add_parser(sub) -> None:
    p = sub.add_parser("diff", help="what moved between two runs (results.json or report folders); "
                       "exit 1 when anything got worse")
    p.add_argument("old", help="the earlier run: a results.json or a report folder")
    p.add_argument("new", help="the later run: a results.json or a report folder")


def cmd_diff(args) -> int:
    """``fxval diff OLD NEW``: print what moved; exit 1 when anything got worse."""
    for path in (args.old, args.new):
        load_run(path)  # both checked before anything is printed
    result = diff_runs(args.old, args.new)
    for line in diff_lines(result):
        print(line)
    return 1 if result.got_worse else 0
