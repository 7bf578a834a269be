"""Quality against cost (fxval.costchart): the Pareto front of an effect's variants."""

from __future__ import annotations

import math

from fxval.costchart import comparison_groups, front_of, pareto_front, write_cost_chart
from fxval.results import CaseResult


def test_pareto_front_minimises_both():
    # (ms, FLIP): c is dominated by b (slower and worse); d ties a on ms with worse FLIP; e is fastest.
    points = [(2.0, 0.10), (5.0, 0.05), (6.0, 0.08), (2.0, 0.20), (1.0, 0.30), (math.nan, 0.0)]
    assert pareto_front(points) == [0, 1, 4]


def test_equal_points_are_both_on_the_front():
    assert pareto_front([(1.0, 1.0), (1.0, 1.0)]) == [0, 1]


def _case(variant, ms, flip, mode="isolated"):
    return CaseResult("bloom", variant, "atrium", mode, (64, 36), "draft", {}, None, 1.0,
                      {"flip": flip}, {}, {}, [], True, timings={"realtime_ms": {"total": ms}})


def test_fronts_are_per_comparison_and_cheapest_first(tmp_path):
    cases = [_case("seed", 2.0, 0.09), _case("mipchain", 1.0, 0.04), _case("slow", 9.0, 0.05),
             _case("seed", 30.0, 0.09, "end_to_end"), _case("mipchain", 31.0, 0.04, "end_to_end")]
    groups = comparison_groups(cases)
    assert sorted(k[1] for k in groups) == ["end_to_end", "isolated"]
    assert [c.variant for c in front_of(groups[("atrium", "isolated", (64, 36))])] == ["mipchain"]
    assert [c.variant for c in front_of(groups[("atrium", "end_to_end", (64, 36))])] == ["seed", "mipchain"]
    write_cost_chart(tmp_path / "bloom.png", "bloom", cases)
    assert (tmp_path / "bloom.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
