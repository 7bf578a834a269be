"""A realtime product that several cases read (the deferred pipeline's lit frame) is rendered once per GPU
session, so its passes are no one case's: each case's ``realtime_ms`` holds only its variant's own passes,
and results.json reports each product render once, at the top level (``shared_passes``), naming the cases
that read it. A warm run, whose frames come from the cache and which renders no product, reports exactly
what the cold one did.

Two bloom ``end_to_end`` cases on its default scene, rendered for real at 64x36 into a new cache, twice.
"""

from __future__ import annotations

import json

import pytest

from fxval.cache import RenderCache
from fxval.results import CaseResult, RunResult

RESOLUTION = (64, 36)
VARIANTS = ["seed", "mipchain"]
LIT_PASSES = {"gbuffer", "shadow_maps", "lighting", "resolve"}  # the lit frame's (fxval's deferred pipeline)


@pytest.fixture(scope="module")
def cold_and_warm(tmp_path_factory):
    from fxval.run import plan, run

    root = tmp_path_factory.mktemp("shared")
    specs = plan(["bloom"], scene="atrium", variants=VARIANTS, mode="end_to_end", resolution=RESOLUTION)
    assert len(specs) == 2
    runs = {}
    for name in ("cold", "warm"):
        result = run(specs, root / name, cache=RenderCache(root / "cache"), quiet=True)
        runs[name] = (result, json.loads((root / name / "results.json").read_text()), root / name)
    return runs


def _own_passes_only(case: dict) -> None:
    ms = case["timings"]["realtime_ms"]
    own = {k: v for k, v in ms.items() if k != "total"}
    assert own and not set(own) & LIT_PASSES, ms
    assert ms["total"] == pytest.approx(sum(own.values()))


@pytest.mark.parametrize("name", ["cold", "warm"])
def test_the_lit_frame_is_reported_once_and_in_no_case(cold_and_warm, name):
    result, doc, _ = cold_and_warm[name]
    assert all(c.status != "error" for c in result.cases), [c.error for c in result.cases]
    [lit] = doc["shared_passes"]
    assert lit["product"] == "lit" and lit["scene"] == "atrium" and lit["resolution"] == list(RESOLUTION)
    assert set(lit["ms"]) == LIT_PASSES | {"total"}
    assert lit["ms"]["total"] == pytest.approx(sum(v for k, v in lit["ms"].items() if k != "total"))
    assert lit["ms"]["total"] > 0
    assert sorted(lit["cases"]) == sorted(c["effect"] + "-" + c["variant"] + "-atrium-end_to_end"
                                          for c in doc["cases"])
    for case in doc["cases"]:
        _own_passes_only(case)
        assert case["timings"]["shared"] == [lit["key"]]
        assert "shared_passes" not in case  # the products' ms are at the top level only


def test_a_warm_run_reports_what_the_cold_one_did(cold_and_warm):
    (cold, cold_doc, _), (warm, warm_doc, _) = cold_and_warm["cold"], cold_and_warm["warm"]
    assert all(c.timings["realtime_cached"] for c in warm.cases)
    assert not any(c.timings["realtime_cached"] for c in cold.cases)
    assert warm_doc["shared_passes"] == cold_doc["shared_passes"]
    assert [c["timings"]["realtime_ms"] for c in warm_doc["cases"]] == \
        [c["timings"]["realtime_ms"] for c in cold_doc["cases"]]


def test_the_report_shows_own_and_shared_ms_apart(cold_and_warm):
    _, doc, folder = cold_and_warm["warm"]
    html = (folder / "index.html").read_text()
    [lit] = doc["shared_passes"]
    assert html.count('id="shared-passes"') == 1  # the table, once per report
    assert "<h2>Shared realtime passes</h2>" in html
    assert html.count("lit frame</a>") == 2  # each case's view names what it read ...
    assert html.count("shared by 2 cases") == 2  # ... and how many cases share it


def test_results_without_shared_passes_still_load(cold_and_warm, tmp_path):
    from fxval.diff import load_run

    _, doc, _ = cold_and_warm["cold"]
    old = {k: v for k, v in doc.items() if k != "shared_passes"}
    for case in old["cases"]:
        case["timings"].pop("shared")
    (tmp_path / "old.json").write_text(json.dumps(old))
    (tmp_path / "new.json").write_text(json.dumps(doc))
    assert load_run(tmp_path / "old.json")["shared_passes"] is None
    assert [e["key"] for e in load_run(tmp_path / "new.json")["shared_passes"]] == [doc["shared_passes"][0]["key"]]


def _case(variant: str, shared: dict) -> CaseResult:
    return CaseResult("bloom", variant, "atrium", "end_to_end", (64, 36), "draft", {}, None, 1.0, {}, {}, {}, [],
                      True, timings={"realtime_ms": {"bloom": 1.0, "total": 1.0}, "shared": list(shared)},
                      shared_passes=shared)


def test_a_product_rendered_twice_is_listed_once_as_first_timed():
    first = {"product": "lit", "scene": "atrium", "resolution": [64, 36], "frames": [1, 2],
             "ms": {"gbuffer": 2.0, "total": 2.0}}
    again = {**first, "ms": {"gbuffer": 3.0, "total": 3.0}}  # on another farm worker, say
    run = RunResult(environment={}, cases=[_case("a", {"k": first}), _case("b", {"k": again}), _case("c", {})])
    assert run.shared_passes() == [{"key": "k", **first, "cases": ["bloom-a-atrium-end_to_end",
                                                                    "bloom-b-atrium-end_to_end"]}]
    assert run.to_json()["shared_passes"] == run.shared_passes()


def test_an_xdist_workers_cases_keep_the_products_they_read():
    from types import SimpleNamespace

    from fxval.pytest_plugin import FxvalSession

    lit = {"product": "lit", "scene": "atrium", "resolution": [64, 36], "frames": [1, 2],
           "ms": {"gbuffer": 2.0, "total": 2.0}}
    worker = FxvalSession(config=SimpleNamespace(), cases=[_case("a", {"k": lit}), _case("b", {})], tests=["t1", "t2"])
    controller = FxvalSession(config=SimpleNamespace())
    controller.merge(worker.worker_part())
    assert [c.shared_passes for c in controller.cases] == [{"k": lit}, {}]
    assert RunResult(environment={}, cases=controller.cases).shared_passes() == \
        RunResult(environment={}, cases=worker.cases).shared_passes()
