"""Assertions for test suites that use fxval (see :mod:`fxval.pytest_plugin`)."""

from __future__ import annotations

from pathlib import Path

from fxval.effects import parse_threshold
from fxval.results import CaseResult


def failure_lines(result: CaseResult, output_dir: Path | None = None) -> list[str]:
    """One line per failed bound: metric, value, bound, noise floor, error map."""
    lines = []
    for name, bound in result.thresholds.items():
        key, kind = parse_threshold(name)
        if key.startswith("figures."):
            value, floor = result.figures.get(key.split(".", 1)[1]), None
        else:
            value, floor = result.metrics.get(key), result.noise_floor.get(key)
        if value is None or value != value:  # missing or NaN: not measured, so not within any bound
            lines.append(f"{key}: no value, bound {name} = {bound:g}")
            continue
        if (value > bound) if kind == "max" else (value < bound):
            op = ">" if kind == "max" else "<"
            floor_text = f", noise floor {floor:.4g}" if floor is not None else ""
            lines.append(f"{key} = {value:.4g} {op} {name} = {bound:g}{floor_text}")
    return lines


def assert_passes(result: CaseResult, *, output_dir: Path | None = None) -> None:
    """Fail with a message naming each metric, its value, the bound, the noise floor and the error map."""
    __tracebackhide__ = True
    if result.status == "error":  # no metric to judge: never a pass
        raise AssertionError(f"{result.case_id} could not be computed: {result.error}")
    lines = failure_lines(result)
    if lines:
        error_map = result.images.get("error", "")
        root = output_dir if output_dir is not None else result.root
        if root is not None and error_map:
            error_map = str(Path(root) / error_map)
        raise AssertionError(
            f"{result.case_id} fails its fxval thresholds:\n  " + "\n  ".join(lines)
            + (f"\n  error map: {error_map}" if error_map else "")
        )
