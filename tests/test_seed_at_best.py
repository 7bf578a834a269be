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


def test_the_fixes_section_opens_the_document_with_doing_nothing_and_says_where_a_fix_does_not_help(tmp_path):
    import json

    from fxval.cache import RenderCache
    from fxval.run import plan, run
    from fxval.skill import headline

    result = run(plan(["bloom"], scene="atrium", variants=["none", "seed", "seed_high_threshold", "mipchain"],
                      mode="isolated", resolution=(96, 54)), tmp_path / "out", cache=RenderCache(tmp_path / "c"),
                 quiet=True)
    doc = tmp_path / "doc.md"
    doc.write_text("# title\n\nintro\n\n## dof\n\nold dof\n")
    assert seed_at_best.main(["fixes", str(tmp_path / "out" / "results.json"), "--doc", str(doc)]) == 0
    text = doc.read_text()
    assert text.index("## " + seed_at_best.FIXES) < text.index("## dof") and "old dof" in text
    rows = [line for line in text.splitlines() if line.startswith("| ") and "atrium" in line]
    assert rows[0].startswith("| none | identity | atrium | isolated |")  # doing nothing first
    assert "mipchain" not in text  # fxval's own variants are not the paper's
    cases = {c.variant: c for c in result.cases}
    # Measured at 96x54: the seed (threshold 0.02) is worse than no bloom, its fix no different from it.
    assert (cases["seed"].skill_grade, cases["seed_high_threshold"].skill_grade) == ("worse", "no_difference")
    for name in ("seed", "seed_high_threshold"):
        [row] = [r for r in rows if r.startswith(f"| {name} |")]
        assert f"| {headline(cases[name].skill):.3f} |" in row
    [seed] = [r for r in rows if r.startswith("| seed |")]
    assert "worse than doing nothing (worse on " in seed and "relmse" in seed
    [fix] = [r for r in rows if r.startswith("| seed_high_threshold |")]
    assert "the paper's fix does not help on this scene: no better than doing nothing (within the noise)" in fix
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"cases": "none"}))
    assert seed_at_best.main(["fixes", str(bad), "--doc", str(doc)]) == 2
