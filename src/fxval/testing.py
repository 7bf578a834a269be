"""Assertions for test suites that use fxval (see :mod:`fxval.pytest_plugin`).

Every verdict here comes from :func:`fxval.judge.judge`, the judge of ``fxval run`` and ``results.json``.
"""

from __future__ import annotations

from pathlib import Path

from fxval.judge import Check, bounds_from
from fxval.results import CaseResult


def failures(result: CaseResult) -> list[Check]:
    """The failed checks of ``result`` (structured: metric, value, bound, op, noise floor, kind, source).

    A metric that is missing or NaN (a case that could not be computed) fails every bound on it.
    """
    return result.verdict.failures


def failed_metrics(result: CaseResult) -> set[str]:
    """The names of what ``result`` fails: {'relmse', 'figures.energy_ratio', ...}."""
    return {f.metric for f in failures(result)}


def failure_lines(result: CaseResult) -> list[str]:
    """One line per failed bound: metric, value, bound, noise floor (made from :func:`failures`)."""
    return [f.line() for f in failures(result)]


def rejudge(result: CaseResult, thresholds) -> CaseResult:
    """``result`` judged by other bounds (``{name: bound}`` or a list of :class:`fxval.judge.Bound`): its
    ``status``, ``passed`` and ``failures`` are those of the new verdict (an error case stays an error)."""
    bounds = bounds_from(thresholds) if isinstance(thresholds, dict) else list(thresholds)
    return result.judged_by(bounds)


def judged_as(result: CaseResult, variant: str, effect_name: str | None = None) -> CaseResult:
    """``result`` judged by the effect's own bounds of ``variant`` on the same scene, mode and resolution
    (a deliberately broken variant has none of its own: judge it by those of the variant it breaks)."""
    from fxval.case import Case
    from fxval.config import stock_bounds

    effect_name = effect_name or result.effect
    spec = Case(effect_name, variant, result.scene, result.mode, tuple(result.resolution), result.quality)
    return rejudge(result, stock_bounds(spec, result.scene))


def assert_passes(result: CaseResult, *, output_dir: Path | None = None) -> None:
    """Fail with a message naming each metric, its value, the bound, the noise floor and the error map.

    A case that could not be computed never passes, nor does one that no bound applies to (unjudged).
    """
    __tracebackhide__ = True
    if result.status == "error":  # no metric to judge: never a pass
        raise AssertionError(f"{result.case_id} could not be computed: {result.error}")
    verdict = result.verdict
    if verdict.status == "unjudged":
        raise AssertionError(
            f"no bounds apply to {result.case_id} ({result.scene}, {result.mode}, "
            f"{result.resolution[0]}x{result.resolution[1]}): add thresholds or approve a baseline "
            "(fxval approve --metrics, or pytest --fxval-approve)"
            + (f"; its approval does not apply: {result.approval_note}" if result.approval_note else ""))
    lines = [f.line() for f in verdict.failures]
    if lines:
        error_map = result.images.get("error", "")
        root = output_dir if output_dir is not None else result.root
        if root is not None and error_map:
            error_map = str(Path(root) / error_map)
        raise AssertionError(
            f"{result.case_id} fails its fxval thresholds:\n  " + "\n  ".join(lines)
            + (f"\n  error map: {error_map}" if error_map else "")
        )
