"""The one judge: a case's metrics and figures against the bounds that apply to it.

Every verdict of fxval comes from :func:`judge` (``results.json``, ``fxval run``'s summary and exit
status, the report, :mod:`fxval.testing` and the pytest plugin): it returns structured
:class:`Check` records, and the readable failure lines are made from them, never the other way round.

A bound (:class:`Bound`) is one threshold name (``max_relmse``, ``min_ssim``, ``max_figures.NAME``, ...),
its value, and where it comes from:

* ``kind``: ``"accuracy"``, a claim about fxval that holds on every scene and resolution (e.g. direct
  shading equals Mitsuba's), ``"regression"``, the quality of an effect on one case, as approved, or
  ``"quality"``, a floor under the case's skill against doing nothing (``min_skill``, the median of its
  metrics' skill, or ``min_skill.METRIC``, see :mod:`fxval.skill`): every skill bound is of this kind,
  wherever it is set;
* ``source``: ``"effect default"`` (``realtime/EFFECT/thresholds.toml``), ``"approved file"`` (an approved
  baseline of metrics, :mod:`fxval.approved`), ``"project"`` (``[tool.fxval]``), ``"command line"`` or
  ``"marker"`` (``@pytest.mark.fxval``); ``where`` names the file or table;
* ``subject``: what the bound judges: ``"variant"`` (the case's realtime frame), or ``"reference"``
  (fxval's ground truth of the case, e.g. that its blur discs match the thin-lens formula: an accuracy
  verdict on fxval, never a pass of the variant; the bounds an effect declares for every variant, its
  thresholds' ``["*"]`` table);
* ``approved``: for a bound made from an approved baseline, the approved value (the bound is that value
  plus its tolerance, see :mod:`fxval.approved`); a value better than the approved one by more than the
  tolerance is reported as ``improved``.

A value that is missing or NaN is within no bound (it fails, "no value"; a skill that could not be measured
fails its bound with the reason). A figure that the effect
reports as not measurable on this case (``not_measurable``: name -> reason, e.g. "12 pixels in focus, at
least 64 needed") is neither: its checks say "not measurable" with the reason and do not fail the case.
A case with no bound at all, or none of its variant that could be measured, is ``unjudged``: never a pass
(a failed bound of its reference still fails it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from fxval.skill import headline

KINDS = ("accuracy", "regression", "quality")
SUBJECTS = ("variant", "reference")
SOURCES = ("effect default", "approved file", "project", "command line", "marker", "given")
OUTCOMES = ("pass", "fail", "improved", "not_measurable")


@dataclass(frozen=True)
class Bound:
    name: str  # a threshold name: max_relmse, min_ssim, max_figures.energy_ratio, ...
    value: float
    kind: str = "regression"
    source: str = "given"
    where: str = ""  # the file or table it comes from
    approved: float | None = None  # the approved value behind a bound of an approved baseline
    subject: str = "variant"  # what it judges: the variant's frame, or fxval's reference of the case

    def __post_init__(self):
        if is_skill_bound(self.name):
            if self.kind == "accuracy":
                raise ValueError(f"bound '{self.name}': a skill bound is a floor on quality, never an accuracy claim")
            object.__setattr__(self, "kind", "quality")
        if self.kind not in KINDS:
            raise ValueError(f"bound kind '{self.kind}': expected one of {', '.join(KINDS)}")
        if self.subject not in SUBJECTS:
            raise ValueError(f"bound subject '{self.subject}': expected one of {', '.join(SUBJECTS)}")
        if self.source not in SOURCES:
            raise ValueError(f"bound source '{self.source}': expected one of {', '.join(SOURCES)}")

    @property
    def metric(self) -> str:
        """'relmse' or 'figures.NAME'."""
        from fxval.effects import parse_threshold

        return parse_threshold(self.name)[0]

    @property
    def op(self) -> str:
        """The relation a value must hold: '<=' for a max_ bound, '>=' for a min_ bound."""
        from fxval.effects import parse_threshold

        return "<=" if parse_threshold(self.name)[1] == "max" else ">="


def is_skill_bound(name: str) -> bool:
    """Whether the threshold ``name`` bounds the skill (``min_skill``, ``min_skill.METRIC``)."""
    return name == "min_skill" or name.startswith("min_skill.")


@dataclass(frozen=True)
class Check:
    """One bound judged: the metric, its value, the bound, the relation, the noise floor, and the outcome."""

    metric: str
    name: str
    value: float | None  # None: not measured
    bound: float
    op: str  # the relation the value must hold ('<=' or '>=')
    noise_floor: float | None
    kind: str
    source: str
    where: str = ""
    approved: float | None = None
    # "pass", "fail", "improved" (a pass, clearly better than the approved value) or "not_measurable"
    outcome: str = "pass"
    margin: float | None = None  # distance to the bound, positive inside it; None when not measured
    reason: str = ""  # why a figure is not measurable on this case
    subject: str = "variant"  # what the bound judges (Bound.subject)

    @property
    def passed(self) -> bool:
        return self.outcome != "fail"

    def line(self) -> str:
        """One readable line: 'relmse = 0.00021 > max_relmse = 0.0001, noise floor 1.9e-06'."""
        if self.outcome == "not_measurable":
            return f"{self.metric}: not measurable ({self.reason}), bound {self.name} = {self.bound:g} not applied"
        if self.value is None:
            why = f" ({self.reason})" if self.reason else ""
            return f"{self.metric}: no value{why}, bound {self.name} = {self.bound:g}"
        if self.outcome == "improved":
            return (f"{self.metric} = {self.value:.4g} improved on its approved value {self.approved:.4g} "
                    f"(bound {self.name} = {self.bound:g})")
        violated = {"<=": ">", ">=": "<"}[self.op] if self.outcome == "fail" else self.op
        text = f"{self.metric} = {self.value:.4g} {violated} {self.name} = {self.bound:g}"
        if self.noise_floor is not None:
            text += f", noise floor {self.noise_floor:.4g}"
        if self.approved is not None:
            text += f", approved {self.approved:.4g}" + (f" in {self.where}" if self.where else "")
        return text


@dataclass
class Verdict:
    checks: list[Check] = field(default_factory=list)

    @property
    def status(self) -> str:
        """'fail' (one fails), 'unjudged' (no bound of the variant applies, or none could be measured: the
        bounds of its reference alone never pass it) or 'pass'."""
        if self.failures:
            return "fail"
        if all(c.outcome == "not_measurable" or c.subject != "variant" for c in self.checks):
            return "unjudged"
        return "pass"

    def with_outcome(self, outcome: str) -> list[Check]:
        return [c for c in self.checks if c.outcome == outcome]

    failures = property(lambda self: self.with_outcome("fail"))
    not_measurable = property(lambda self: self.with_outcome("not_measurable"))
    improved = property(lambda self: self.with_outcome("improved"))


def _number(value) -> float | None:
    if value is None or isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    value = float(value)
    return None if math.isnan(value) else value


def check(bound: Bound, metrics: dict, figures: dict, noise_floor: dict, not_measurable: dict | None = None, *,
          skill: dict | None = None, skill_reason: str | None = None) -> Check:
    """Judge one bound (see the module docstring); ``skill``: the case's skill by metric, with
    ``skill_reason``, why it is not measurable where it is not."""
    metric = bound.metric
    if metric == "skill" or metric.startswith("skill."):
        return _check_skill(bound, skill or {}, skill_reason)
    reason = (not_measurable or {}).get(metric.split(".", 1)[1]) if metric.startswith("figures.") else None
    if reason is not None:
        return Check(metric=metric, name=bound.name, value=None, bound=float(bound.value), op=bound.op,
                     noise_floor=None, kind=bound.kind, source=bound.source, where=bound.where,
                     approved=bound.approved, outcome="not_measurable", reason=str(reason), subject=bound.subject)
    if metric.startswith("figures."):
        value, floor = _number((figures or {}).get(metric.split(".", 1)[1])), None
    else:
        value, floor = _number((metrics or {}).get(metric)), _number((noise_floor or {}).get(metric))
    common = dict(metric=metric, name=bound.name, value=value, bound=float(bound.value), op=bound.op,
                  noise_floor=floor, kind=bound.kind, source=bound.source, where=bound.where,
                  approved=bound.approved, subject=bound.subject)
    if value is None:
        return Check(**common, outcome="fail")
    margin = bound.value - value if bound.op == "<=" else value - bound.value
    outcome = "pass" if margin >= 0 else "fail"
    if outcome == "pass" and bound.approved is not None and not metric.startswith("figures."):
        tolerance = abs(bound.value - bound.approved)
        better = bound.approved - value if bound.op == "<=" else value - bound.approved
        if tolerance > 0 and better > tolerance:
            outcome = "improved"
    return Check(**common, outcome=outcome, margin=float(margin))


def _check_skill(bound: Bound, skill: dict, reason: str | None) -> Check:
    """A skill bound: the median skill (``min_skill``) or one metric's; a skill not measured fails it."""
    metric = bound.metric
    value = _number(headline(skill) if metric == "skill" else skill.get(metric.split(".", 1)[1]))
    common = dict(metric=metric, name=bound.name, value=value, bound=float(bound.value), op=bound.op,
                  noise_floor=None, kind=bound.kind, source=bound.source, where=bound.where, approved=bound.approved,
                  subject=bound.subject)
    if value is None:
        return Check(**common, outcome="fail", reason=reason or "no skill was measured")
    margin = value - bound.value
    return Check(**common, outcome="pass" if margin >= 0 else "fail", margin=float(margin))


def judge(metrics: dict, figures: dict, noise_floor: dict, bounds: list[Bound], *,
          not_measurable: dict | None = None, skill: dict | None = None, skill_reason: str | None = None) -> Verdict:
    """Every bound of ``bounds`` judged, in order; the one function that decides a verdict.

    ``not_measurable``: the figures the effect could not measure on this case, name -> reason; ``skill``:
    the case's skill by metric (:mod:`fxval.skill`), ``skill_reason`` why it is not measurable where not."""
    return Verdict([check(b, metrics, figures, noise_floor, not_measurable, skill=skill, skill_reason=skill_reason)
                    for b in bounds])


def bounds_from(thresholds: dict, *, kind: str = "regression", source: str = "given", where: str = "",
                subject: str = "variant") -> list[Bound]:
    """Plain ``{name: bound}`` thresholds as bounds of one kind, source and subject."""
    return [Bound(name, float(value), kind=kind, source=source, where=where, subject=subject)
            for name, value in thresholds.items()]
