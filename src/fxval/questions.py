"""The three questions a run answers, counted apart and never folded into one word.

* **Is fxval right?** The accuracy bounds (kind "accuracy": calibration, the reference's thin-lens CoC,
  energy, doing nothing's frame): a case's hold when none of them fails.
* **Did it change?** The regression bounds (kind "regression": the stock tables, an approved baseline, the
  user's): a case is regressed when one fails, improved when one is clearly better than approved and none
  fails, unchanged when all hold, and has no regression verdict where none applies.
* **How good is it?** Skill against doing nothing (:mod:`fxval.skill`): a grade, never a failure by itself;
  where the user set a floor under it (a bound of kind "quality": ``min_skill``, ``min_skill.METRIC``), a
  case's hold when none of them fails.

The run's exit status keeps its own meaning (a failed bound of any kind, a case that could not be
computed, or one that no bound judged: 1); these counts say which question it failed on. :meth:`Answers.banner`
is the one line that heads a report: the three answers side by side, never one PASS.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import SimpleNamespace

from fxval.skill import headline, no_better

HALF = 0.5  # "removes more than half of doing nothing's error"


@dataclass(frozen=True)
class Answers:
    accuracy_cases: int  # cases with at least one accuracy bound judged
    accuracy_hold: int
    regression_cases: int  # cases with at least one regression bound judged
    unchanged: int
    improved: int
    regressed: int
    without_regression: int  # computed cases no regression bound judged
    graded: int  # cases with a skill grade other than doing nothing itself
    better: int
    better_than_half: int
    no_better: int
    mixed: int
    not_measurable: int
    errors: int
    quality_cases: int = 0  # cases with at least one quality (skill) bound judged
    quality_hold: int = 0
    unjudged: int = 0  # computed cases no bound of their variant judged

    def accuracy_line(self) -> str:
        if not self.accuracy_cases:
            return "Is fxval right? no accuracy bound applies to these cases"
        return (f"Is fxval right? accuracy bounds hold on {self.accuracy_hold} of {self.accuracy_cases} cases"
                + ("" if self.accuracy_hold == self.accuracy_cases
                   else f" (fail on {self.accuracy_cases - self.accuracy_hold})"))

    def regression_line(self) -> str:
        text = (f"Did it change? {self.unchanged} of {self.regression_cases} cases unchanged since approved, "
                f"{self.improved} improved, {self.regressed} regressed")
        return text + f"; {self.without_regression} with no regression bound (not judged on this question)"

    def skill_text(self) -> str:
        return (f"Skill against doing nothing: {self.better} of {self.graded} cases better, {self.no_better} no "
                f"better than doing nothing, {self.mixed} mixed, {self.not_measurable} not measurable; "
                f"{self.better_than_half} remove more than half of its error (a grade, not a verdict)")

    def quality_bounds_text(self) -> str:
        if not self.quality_cases:
            return ""
        return (f"; skill bounds (min_skill) hold on {self.quality_hold} of {self.quality_cases} cases"
                + ("" if self.quality_hold == self.quality_cases
                   else f" (fail on {self.quality_cases - self.quality_hold})"))

    def quality_line(self) -> str:
        return f"How good is it? {self.skill_text()}{self.quality_bounds_text()}"

    def banner(self) -> str:
        """The report's and the summary's first line: each question's answer in a few words."""
        if self.accuracy_cases:
            accuracy = f"accuracy {self.accuracy_hold} of {self.accuracy_cases} hold"
        else:
            accuracy = "no accuracy bound applies"
        changed = f"{self.unchanged} of {self.regression_cases} unchanged since approved"
        if self.improved or self.regressed:
            changed += f" ({self.improved} improved, {self.regressed} regressed)"
        quality = (f"quality: {self.better_than_half} of {self.graded} remove more than half of doing nothing's "
                   f"error, {self.no_better} no better than nothing")
        if self.quality_cases:
            quality += f", skill bounds hold on {self.quality_hold} of {self.quality_cases}"
        parts = [accuracy, changed, quality]
        if self.unjudged:
            parts.append(f"{self.unjudged} unjudged (no bound applies)")
        if self.errors:
            parts.append(f"{self.errors} could not be computed")
        return "; ".join(parts)

    def lines(self) -> list[str]:
        return [self.accuracy_line(), self.regression_line(), self.quality_line()]


def _readable(case):
    """``case`` as :func:`answers` reads it: a :class:`fxval.results.CaseResult` as it is, a case of a
    ``results.json`` (a dict) by its written status, checks, skill and grade."""
    if not isinstance(case, dict):
        return case
    checks = [SimpleNamespace(outcome=c.get("outcome"), kind=c.get("kind")) for c in case.get("checks") or []]
    return SimpleNamespace(status=case.get("status"), checks=checks, skill_grade=case.get("skill_grade"),
                           skill=case.get("skill") or {})


def answers(cases) -> Answers:
    """The three questions' counts over ``cases`` (:class:`fxval.results.CaseResult`, or the cases of a
    ``results.json``)."""
    acc = acc_ok = reg = unchanged = improved = regressed = without = 0
    errors = qual = qual_ok = unjudged = 0
    cases = [_readable(c) for c in cases]
    for case in cases:
        if case.status == "error":
            errors += 1
            continue
        unjudged += case.status == "unjudged"
        checks = [c for c in case.checks if c.outcome != "not_measurable"]
        quality = [c for c in checks if c.kind == "quality"]
        if quality:
            qual += 1
            qual_ok += all(c.outcome != "fail" for c in quality)
        accuracy = [c for c in checks if c.kind == "accuracy"]
        if accuracy:
            acc += 1
            acc_ok += all(c.outcome != "fail" for c in accuracy)
        regression = [c for c in checks if c.kind == "regression"]
        if not regression:
            without += 1
            continue
        reg += 1
        if any(c.outcome == "fail" for c in regression):
            regressed += 1
        elif any(c.outcome == "improved" for c in regression):
            improved += 1
        else:
            unchanged += 1
    grades = [(c.skill_grade or "not_measurable", c.skill) for c in cases
              if c.status != "error" and c.skill_grade != "identity"]
    better = [s for g, s in grades if g == "better"]
    half = sum(1 for s in better if math.isfinite(headline(s)) and headline(s) > HALF)
    return Answers(accuracy_cases=acc, accuracy_hold=acc_ok, regression_cases=reg, unchanged=unchanged,
                   improved=improved, regressed=regressed, without_regression=without, graded=len(grades),
                   better=len(better), better_than_half=half, no_better=sum(1 for g, _ in grades if no_better(g)),
                   mixed=sum(1 for g, _ in grades if g == "mixed"),
                   not_measurable=sum(1 for g, _ in grades if g == "not_measurable"), errors=errors,
                   quality_cases=qual, quality_hold=qual_ok, unjudged=unjudged)
