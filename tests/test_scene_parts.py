"""What a case reads of its scene (fxval.scene.parts): the leaves of a scene, the parts each reference
product and effect declares it reads, proven by changing the others, and approvals keyed by them: an edit
a case cannot see keeps its approval, one it can see is named."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from fxval.approved import ApprovedFile, case_scene_digest
from fxval.cache import RenderCache
from fxval.case import make_case
from fxval.references import products, render_reference
from fxval.run import run
from fxval.scene import load_scene
from fxval.scene.geometry import build_geometry
from fxval.scene.parts import GEOMETRY_LEAF, PARTS, changed_leaves, part_digests, read_digest

STUDIO = Path(__file__).parent / "example_project" / "studio.toml"
KEY_INTENSITY = "intensity = [40.0, 38.0, 34.0]"


def _studio(folder: Path, edit=None) -> Path:
    """The example project's studio scene copied into ``folder``, its text edited by ``edit``."""
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "studio.toml"
    text = STUDIO.read_text()
    path.write_text(edit(text) if edit else text)
    return path


def _brighter_key(text: str) -> str:
    assert KEY_INTENSITY in text
    return text.replace(KEY_INTENSITY, "intensity = [42.0, 39.9, 35.7]")


# One edit of each part of the studio.
EDITS = {
    "lights": lambda t: _brighter_key(t).replace("position = [1.2, 0.6, 4.0]", "position = [1.0, 0.9, 3.5]"),
    "ambient": lambda t: t + "\n[ambient]\nradiance = [0.3, 0.3, 0.3]\n",
    "camera": lambda t: t.replace("fov = 45.0", "fov = 40.0"),
    "materials": lambda t: t.replace("albedo = [0.2, 0.5, 0.3]", "albedo = [0.4, 0.5, 0.3]"),
    "meshes": lambda t: t.replace("radius = 0.5\n", "radius = 0.45\n"),
}


def _edited(parts):
    """The edit of each of ``parts`` in turn."""
    def edit(text):
        for part in sorted(parts):
            text = EDITS[part](text)
        return text
    return edit


def _geometry(path: Path):
    return build_geometry(load_scene(str(path)))


def test_a_scene_s_leaves_name_what_changed(tmp_path):
    base = part_digests(_geometry(_studio(tmp_path / "a")))
    assert {"camera.fov", "lights.key.intensity", "lights.fill.position", "materials.gloss.exponent",
            "meshes.sphere.radius", GEOMETRY_LEAF} <= set(base)
    brighter = part_digests(_geometry(_studio(tmp_path / "b", _brighter_key)))
    assert changed_leaves(base, brighter, PARTS) == ["lights.key.intensity"]
    assert changed_leaves(base, brighter, ("camera", "ambient", "materials", "meshes")) == []
    assert read_digest(base, ("camera", "meshes")) == read_digest(brighter, ("camera", "meshes"))
    assert read_digest(base, PARTS) != read_digest(brighter, PARTS)
    # The description is read by no renderer; a moved mesh changes its leaf and the baked geometry.
    described = part_digests(_geometry(_studio(tmp_path / "c", lambda t: t.replace(
        "A gloss sphere and a matte cylinder", "Two objects"))))
    assert described == base
    moved = part_digests(_geometry(_studio(tmp_path / "d", lambda t: t.replace(
        "translate = [-0.6, 0.8, 0.0]", "translate = [-0.5, 0.8, 0.0]"))))
    assert changed_leaves(base, moved, PARTS) == [GEOMETRY_LEAF, "meshes.sphere.transform.translate"]


@pytest.mark.parametrize("name", sorted(p.name for p in products().values() if set(PARTS) - set(p.scene_reads)))
def test_a_reference_renders_the_same_images_whatever_the_parts_it_does_not_read(name, tmp_path):
    """Every part a product leaves out of its ``scene_reads`` is changed (lights: brighter, moved, one
    removed; ambient, camera, materials, meshes where left out) and its images are the same, to float32
    rounding (Dr.Jit sums a pixel's samples in no fixed order); changing a part it reads changes them, so
    the comparison can fail."""
    prod = products()[name]
    left_out = set(PARTS) - set(prod.scene_reads)

    def images(edit_parts, folder):
        geometry = _geometry(_studio(tmp_path / folder, _edited(edit_parts)))
        return render_reference(prod, geometry, (48, 27), spp=prod.spp["draft"], seed=3,
                                cache=RenderCache(tmp_path / f"cache-{folder}")).images

    base = images((), "base")
    same = images(sorted(left_out), "unread")
    for key in prod.outputs:
        np.testing.assert_allclose(same[key], base[key], rtol=1e-6, atol=1e-7, err_msg=f"{name} {key}")
    read = sorted(set(prod.scene_reads) & set(EDITS))[0]
    other = images((read,), "read")
    assert any(not np.allclose(other[k], base[k], rtol=1e-4, atol=1e-5) for k in prod.outputs), read


def test_an_approval_survives_an_edit_its_case_cannot_see_and_names_one_it_can(tmp_path):
    """SSAO on the reference's inputs reads no light: approved on the studio, it is judged by its approval
    after the key light is made brighter, and its metrics are the same. The shading case, which reads the
    lights, is then not judged by its approval, and the note names the leaf that changed; after an edit of
    the description only, both are judged by their approvals."""
    cache = RenderCache(tmp_path / "cache")
    first = _studio(tmp_path / "v1")
    specs = [make_case("ssao", "seed", str(first), mode="isolated", resolution=(64, 36)),
             make_case("shading", "blinn_phong", str(first), resolution=(64, 36))]
    approved_run = run(specs, None, cache=cache, quiet=True)
    assert approved_run.cases[0].status == "unjudged"
    assert not any(b.source == "approved file" for c in approved_run.cases for b in c.bounds)
    approvals = ApprovedFile(tmp_path / "baselines")
    geometry = _geometry(first)
    for spec, case in zip(specs, approved_run.cases):
        approvals.record(spec, geometry, case)
    approvals.save()

    brighter = _studio(tmp_path / "v2", _brighter_key)
    specs2 = [make_case(s.effect, s.variant, str(brighter), mode=s.mode, resolution=s.resolution) for s in specs]
    again = run(specs2, None, cache=cache, quiet=True, approved=ApprovedFile(tmp_path / "baselines"))
    ssao, shading = again.cases
    assert ssao.status == "pass" and {b.source for b in ssao.bounds} == {"approved file"}
    assert ssao.approval_note is None
    for metric in ("ssim", "relmse", "flip"):
        assert ssao.metrics[metric] == pytest.approx(approved_run.cases[0].metrics[metric], rel=1e-5)
    assert not any(b.source == "approved file" for b in shading.bounds)
    assert "lights.key.intensity" in shading.approval_note and "approve it again" in shading.approval_note
    assert case_scene_digest(specs2[0], _geometry(brighter)) == case_scene_digest(specs[0], geometry)

    described = _studio(tmp_path / "v3", lambda t: t.replace("A gloss sphere and a matte cylinder", "Two objects"))
    specs3 = [make_case(s.effect, s.variant, str(described), mode=s.mode, resolution=s.resolution) for s in specs]
    third = run(specs3, None, cache=cache, quiet=True, approved=ApprovedFile(tmp_path / "baselines"))
    assert [c.status for c in third.cases] == ["pass", "pass"]
    assert all(c.approval_note is None and any(b.source == "approved file" for b in c.bounds) for c in third.cases)


def test_an_approval_file_keeps_only_the_scenes_its_cases_name(tmp_path):
    """Each approved scene's leaves are kept once, beside its cases, and dropped with the last of them."""
    import json

    geometry = _geometry(_studio(tmp_path / "v1"))
    other = _geometry(_studio(tmp_path / "v2", _brighter_key))
    spec = make_case("shading", "blinn_phong", str(tmp_path / "v1" / "studio.toml"), resolution=(64, 36))
    result = run([spec], None, cache=RenderCache(tmp_path / "cache"), quiet=True).cases[0]
    approvals = ApprovedFile(tmp_path / "baselines")
    approvals.record(spec, geometry, result)
    approvals.record(spec, other, result)
    approvals.save()
    doc = json.loads((tmp_path / "baselines" / "approved-metrics.json").read_text())
    assert set(doc["scenes"]) == {geometry.digest, other.digest}
    reloaded = ApprovedFile(tmp_path / "baselines")
    reloaded.cases = {k: e for k, e in reloaded.cases.items() if e["scene_digest"] == other.digest}
    reloaded.save()
    doc = json.loads((tmp_path / "baselines" / "approved-metrics.json").read_text())
    assert set(doc["scenes"]) == {other.digest}
    shutil.rmtree(tmp_path / "baselines")


def test_a_reference_is_not_rendered_again_for_a_part_it_does_not_read(tmp_path):
    """Cached by what it reads: the AO reference of the studio, its key light made brighter, is the cached
    one (the test above proves its images would be the same); its camera changed, it is rendered again."""
    prod = products()["ao"]
    cache = RenderCache(tmp_path / "cache")

    def result(folder, edit=None):
        return render_reference(prod, _geometry(_studio(tmp_path / folder, edit)), (32, 18), spp=prod.spp["draft"],
                                seed=5, cache=cache)

    assert not result("v1").cached
    assert result("v2", _brighter_key).cached
    assert not result("v3", lambda t: t.replace("fov = 45.0", "fov = 40.0")).cached


def _effect_modes_leaving_parts_out():
    from fxval.effects import effects

    return sorted((name, mode) for name, eff in effects().items() for mode in eff.modes
                  if set(PARTS) - set(eff.scene_reads.get(mode, PARTS)))


@pytest.mark.parametrize("name,mode", _effect_modes_leaving_parts_out())
def test_an_effect_renders_the_same_frame_whatever_the_parts_its_mode_does_not_read(name, mode, tmp_path):
    """Every variant of an effect, in a mode that declares it reads fewer than every part of the scene, draws
    the same frame, bit for bit, when the parts left out change (the reference's images it reads are the
    same arrays: the reference's own declaration is proven above); a part it reads changes the frame."""
    from fxval.effects import RealtimeRequest, effect
    from fxval.gl import session

    eff = effect(name)
    left_out = set(PARTS) - set(eff.scene_reads[mode])
    base_geometry = _geometry(_studio(tmp_path / "base"))
    unread = _geometry(_studio(tmp_path / "unread", _edited(left_out)))
    assert "ambient" not in left_out
    read = _geometry(_studio(tmp_path / "read", _edited({"ambient"})))
    prod = products()[eff.reference]
    reference = render_reference(prod, base_geometry, (48, 27), spp=prod.spp["draft"], seed=3,
                                 cache=RenderCache(tmp_path / "cache")).images
    for variant in eff.variants.values():
        params = variant.resolve_params(None, where=name)

        def frame(geometry):
            out = eff.render(RealtimeRequest(geometry, (48, 27), variant, params, mode, (0, 1), reference=reference,
                                             effect_params=dict(eff.reference_params), session=session()))
            return out.image, out.extras

        image, extras = frame(base_geometry)
        same, same_extras = frame(unread)
        np.testing.assert_array_equal(same, image, err_msg=f"{name}/{variant.name} {mode}")
        for key in extras:
            np.testing.assert_array_equal(same_extras[key], extras[key], err_msg=f"{name}/{variant.name} {key}")
    other, other_extras = frame(read)
    assert any(not np.array_equal(other_extras[k], extras[k]) for k in extras) or not np.array_equal(other, image)


def test_an_approval_keyed_by_the_whole_scene_still_holds_for_that_scene(tmp_path):
    """Approvals written with the digest of the whole scene in their key judge that same scene still; on an
    edited scene the note says the file does not record what the scene was."""
    import json

    first = _studio(tmp_path / "v1")
    spec = make_case("shading", "blinn_phong", str(first), resolution=(64, 36))
    cache = RenderCache(tmp_path / "cache")
    result = run([spec], None, cache=cache, quiet=True).cases[0]
    approvals = ApprovedFile(tmp_path / "baselines")
    geometry = _geometry(first)
    key = approvals.record(spec, geometry, result)
    approvals.save()
    path = tmp_path / "baselines" / "approved-metrics.json"
    doc = json.loads(path.read_text())
    entry = doc["cases"].pop(key)
    legacy = key.replace(f"@{case_scene_digest(spec, geometry)[:16]}/", f"@{geometry.digest[:16]}/")
    assert legacy != key
    for field in ("scene_reads", "scene_reads_digest"):
        entry.pop(field)
    doc["cases"][legacy] = entry
    doc.pop("scenes")
    path.write_text(json.dumps(doc, indent=2, sort_keys=True) + "\n")
    same = run([spec], None, cache=cache, quiet=True, approved=ApprovedFile(tmp_path / "baselines")).cases[0]
    assert any(b.source == "approved file" and legacy in b.where for b in same.bounds) and same.approval_note is None
    brighter = _studio(tmp_path / "v2", _brighter_key)
    spec2 = make_case("shading", "blinn_phong", str(brighter), resolution=(64, 36))
    other = run([spec2], None, cache=cache, quiet=True, approved=ApprovedFile(tmp_path / "baselines")).cases[0]
    assert not any(b.source == "approved file" for b in other.bounds)
    assert "does not say what it was" in other.approval_note
