"""scripts/seed_at_best.py: every search accounts for each declared parameter of its variant, and a run of
some effects keeps the other effects' sections of the document."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent.parent / "scripts"))
import seed_at_best  # noqa: E402


@pytest.mark.parametrize("name", sorted(seed_at_best.SEARCHES))
def test_every_declared_parameter_is_searched_or_left_out_with_a_reason(name):
    assert seed_at_best.unaccounted(name) is None
    assert all(why.strip() for why in seed_at_best.SEARCHES[name]["left_out"].values())


def test_a_parameter_the_search_forgets_is_refused_before_anything_runs(monkeypatch):
    dof = seed_at_best.SEARCHES["dof"]
    grid = {k: v for k, v in dof["grid"].items() if k != "mix_scale"}
    monkeypatch.setitem(seed_at_best.SEARCHES, "dof", {**dof, "grid": grid})
    assert "'mix_scale' is neither searched nor left out" in seed_at_best.unaccounted("dof")
    assert seed_at_best.run_best(["dof"], res="64x36", refine=0, out=Path("/nonexistent"),
                                 doc=Path("/nonexistent/doc.md")) == 2


def test_the_dof_search_includes_the_mix_weight_that_makes_the_seed_blur():
    assert "mix_scale" in seed_at_best.SEARCHES["dof"]["grid"]


def test_a_run_of_some_effects_keeps_the_other_sections(tmp_path):
    doc = tmp_path / "doc.md"
    doc.write_text("# title\n\nintro\n\n## dof\n\nold dof\n\n## bloom\n\nbloom text\n| a |\n\n## fur\n\nfur text\n")
    kept = seed_at_best.kept_sections(doc, {"dof"})
    assert kept == {"bloom": "## bloom\n\nbloom text\n| a |\n", "fur": "## fur\n\nfur text\n"}
    seed_at_best.write_doc(doc, "64x36", 0, [("dof", "## dof\n\nnew dof\n")], {"gl_renderer": "llvmpipe"})
    text = doc.read_text()
    assert text.index("## dof\n\nnew dof") < text.index("## bloom\n\nbloom text") < text.index("## fur")
    assert "old dof" not in text
