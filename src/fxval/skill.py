"""Skill: how much of doing nothing's error a variant removes, per metric.

``skill = 1 - error(variant) / error(identity)``, both against the same reference, on the same scene, mode,
resolution, quality and mask, where the identity is the effect's doing-nothing variant
(:attr:`fxval.effects.Effect.identity`): 1 is the ground truth, 0 is doing nothing, negative is worse than
nothing. The error of a metric is the metric itself for RMSE, relMSE and FLIP, and 1 - SSIM for SSIM. PSNR
has no skill of its own: it is the RMSE on a log scale (its skill would be 1 - (1 - skill_rmse)^2, the
skill of the MSE), so it adds nothing the RMSE's does not say.

Beside each skill, its noise share: the noise floor's error (two references of independent seeds) over
doing nothing's. A skill within that share of 0 is no difference from doing nothing: two references
differ by as much. A variant is graded, over its metrics:

* ``better``: beyond the noise share on some metric, and worse on none;
* ``worse``: beyond it below 0 on some metric, and better on none;
* ``mixed``: better on one metric, worse on another;
* ``no_difference``: within the noise share on every metric;
* ``identity``: the identity variant itself, whose skill is 0 by definition;
* ``not_measurable``: no skill could be measured (the effect has no identity, the identity's frame could
  not be computed, its error is 0 or not a number, or the case itself could not be computed).

An effect's error figures (a figure that is 0 at the ground truth, such as DoF's CoC error) have a skill
too, measured the same way and keyed ``figures.NAME``; the grade and the headline are the image metrics'.

``worse`` and ``no_difference`` are "no better than doing nothing" (:func:`no_better`). Nothing here is a
verdict: a skill that is not measurable is never a pass, and never a failure by itself.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

SKILL_METRICS = ("ssim", "rmse", "relmse", "flip")
FIGURE_PREFIX = "figures."  # the skill of an effect's error figure NAME is keyed "figures.NAME"
GRADES = ("better", "mixed", "no_difference", "worse", "identity", "not_measurable")
NO_BETTER = ("no_difference", "worse")


def error_of(metric: str, value) -> float:
    """The error that ``value`` of ``metric`` stands for (1 - SSIM for SSIM; the others as they are);
    NaN where the value is missing or not a number."""
    try:
        value = float(value)
    except (TypeError, ValueError):
        return math.nan
    if not math.isfinite(value):
        return math.nan
    return 1.0 - value if metric == "ssim" else value


@dataclass
class Skill:
    """One case's skill per metric, the noise floor's share of doing nothing's error per metric, its
    grade, the identity variant it was measured from, and why it is not measurable where it is not."""

    skill: dict = field(default_factory=lambda: {m: math.nan for m in SKILL_METRICS})
    noise_share: dict = field(default_factory=lambda: {m: math.nan for m in SKILL_METRICS})
    grade: str = "not_measurable"
    identity: str | None = None
    reason: str | None = None

    def fields(self) -> dict:
        """The :class:`fxval.results.CaseResult` fields of this skill."""
        return {"skill": dict(self.skill), "skill_noise_share": dict(self.noise_share), "skill_grade": self.grade,
                "skill_identity": self.identity, "skill_reason": self.reason}


def skill_not_measurable(reason: str, identity: str | None = None) -> Skill:
    return Skill(identity=identity, reason=reason)


def measure_skill(metrics: dict, zero: dict, floor: dict, *, identity: str, is_identity: bool = False,
                  figures: dict | None = None) -> Skill:
    """The skill of a case whose metrics are ``metrics``, doing nothing's on the same pixels ``zero`` and
    the noise floor's ``floor`` (each by metric name). A metric whose doing-nothing error is 0 or not a
    number, or whose own error is not a number, has no skill (NaN); with none measured, the skill is not
    measurable.

    ``figures``: the effect's error figures (:attr:`fxval.effects.Effect.error_figures`, each 0 at the
    ground truth), name -> (the case's value, doing nothing's, its noise floor's): their skill is measured
    as the metrics' are, keyed ``figures.NAME``, and reported beside them; the grade and the headline stay
    the image metrics' (:data:`SKILL_METRICS`), so that a figure measured on a test scene of its own (DoF's
    discs) does not decide what the case's image says."""
    errors = [(m, error_of(m, metrics.get(m)), error_of(m, zero.get(m)), error_of(m, floor.get(m)))
              for m in SKILL_METRICS]
    keys = {name: f"{FIGURE_PREFIX}{name}" for name in sorted(figures or {})}  # never an image metric's name
    errors += [(key, *(error_of(key, v) for v in figures[name])) for name, key in keys.items()]
    skill, share, unmeasured = {}, {}, []
    for m, e, e0, en in errors:
        if not (math.isfinite(e0) and e0 > 0):
            skill[m], share[m] = math.nan, math.nan
            unmeasured.append(f"{m}: doing nothing's error is {e0:g}")
            continue
        skill[m] = 0.0 if is_identity else (1.0 - e / e0 if math.isfinite(e) else math.nan)
        share[m] = en / e0 if math.isfinite(en) else math.nan
        if not math.isfinite(skill[m]):
            unmeasured.append(f"{m}: the case's error is {e:g}")
    if all(not math.isfinite(skill[m]) for m in SKILL_METRICS):
        return Skill(skill, share, "not_measurable", identity, "; ".join(unmeasured))
    grade = "identity" if is_identity else grade_of(skill, share)
    reason = None if grade != "not_measurable" else "no noise floor on any metric: no difference from noise can be told"
    return Skill(skill, share, grade, identity, reason)


def skill_names(skill: dict | None) -> list[str]:
    """The names ``skill`` holds, in the order to show them: the image metrics', then the figures'."""
    skill = skill or {}
    return [m for m in SKILL_METRICS if m in skill] + sorted(k for k in skill if k.startswith(FIGURE_PREFIX))


def image_skill(skill: dict | None) -> dict:
    """The image metrics' part of ``skill`` (what the grade and the headline are taken over)."""
    return {m: v for m, v in (skill or {}).items() if m in SKILL_METRICS}


def grade_of(skill: dict, share: dict) -> str:
    """The grade (see the module) of per-metric ``skill`` with its ``share``. A metric whose noise share
    is not a number cannot tell a difference from noise, and is left out; none left is not measurable."""
    sides = []
    for m, s in image_skill(skill).items():
        n = share.get(m, math.nan)
        if not (math.isfinite(s) and math.isfinite(n)):
            continue
        sides.append(1 if s > n else -1 if s < -n else 0)
    if not sides:
        return "not_measurable"
    if 1 in sides:
        return "mixed" if -1 in sides else "better"
    return "worse" if -1 in sides else "no_difference"


def headline(skill: dict | None) -> float:
    """A case's skill in one number, to sort by: the median of its metrics' (one metric's outlier, such as
    relMSE's on a few dark pixels, does not decide it), NaN where none is measurable. The grade, not this
    number, says whether it differs from doing nothing."""
    values = sorted(float(v) for v in image_skill(skill).values() if isinstance(v, (int, float)) and math.isfinite(v))
    if not values:
        return math.nan
    mid = len(values) // 2
    return values[mid] if len(values) % 2 else (values[mid - 1] + values[mid]) / 2


def no_better(grade: str | None) -> bool:
    """Whether ``grade`` says the variant is no better than doing nothing (worse, or no difference)."""
    return grade in NO_BETTER


def describe(grade: str | None, origin: str = "") -> str:
    """One plain line for a grade, saying so of a paper's fix where it does not help."""
    if grade == "identity":
        return "doing nothing: the zero of skill"
    if grade in (None, "not_measurable"):
        return "skill not measurable"
    if no_better(grade):
        what = "worse than doing nothing" if grade == "worse" else "no better than doing nothing (within the noise)"
        return f"the paper's fix does not help on this scene: {what}" if origin == "paper_fix" else what
    if grade == "mixed":
        return "better than doing nothing on some metrics, worse on others"
    return "removes part of doing nothing's error"
