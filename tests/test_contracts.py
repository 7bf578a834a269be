"""The declared contracts between effects, frame shaders, references and the core, checked before anything
renders: hooks a variant must define, typed options, inputs read from declared outputs."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from types import SimpleNamespace

import pytest

from fxval.effects import FromRealtime, FromReference, Variant, check_cases, effect, effects
from fxval.errors import InputError
from fxval.gl import glsl_functions

REALTIME = Path(__file__).resolve().parents[1] / "realtime"


def _spec(effect_name: str, variant: str):
    return SimpleNamespace(effect=effect_name, variant=variant)


def test_every_frame_shader_declares_exactly_the_prototypes_its_glsl_leaves_open():
    for eff in effects().values():
        for variant in eff.variants.values():
            for frame in eff.frame_shaders(variant):
                source = "\n".join(p.read_text() for p in frame.fragment)
                # Left open: declared and not defined by the frame's own parts (the deferred lighting pass
                # declares its metallic-roughness BRDF, which a later part of the frame defines).
                defined = glsl_functions(source, bodies=True)
                prototypes = {k: v for k, v in glsl_functions(source, bodies=False).items() if k not in defined}
                declared = {h.name for h in frame.hooks}
                assert declared == set(prototypes), (eff.name, frame.label)
                for hook in frame.hooks:
                    [(returns, types)] = prototypes[hook.name]  # the frame's prototype is the declared hook
                    assert hook.problem(f"{returns} {hook.name}({', '.join(f'{t} a{i}' for i, t in enumerate(types))}) {{}}") is None
                    assert hook.name not in glsl_functions(source, bodies=True)  # and the frame defines none


def test_every_shipped_variant_passes_its_effects_checks():
    check_cases([_spec(e.name, v) for e in effects().values() for v in e.variants])


def test_a_variant_missing_a_hook_fails_at_plan_time_with_its_name(broken_variant, tmp_path):
    glsl = tmp_path / "misnamed.glsl"
    glsl.write_text("float occlusion(vec3 P, vec3 N, ivec2 px) { return 1.0; }\n")
    name = broken_variant("ssao", Variant("misnamed", glsl))
    with pytest.raises(InputError, match=r"variant 'misnamed' .*misnamed\.glsl.*does not define the hook "
                                         r"`float ambient_occlusion\(vec3 P, vec3 N, ivec2 px\)`"):
        check_cases([_spec("ssao", name)])


def test_a_hook_with_another_signature_is_named(broken_variant, tmp_path):
    glsl = tmp_path / "flat_vec.glsl"
    glsl.write_text("// float ambient_occlusion(vec3 P, vec3 N, ivec2 px) { in a comment: not a definition }\n"
                    "float ambient_occlusion(vec3 P, vec3 N) { return 1.0; }\n")
    name = broken_variant("ssao", Variant("flat_vec", glsl))
    with pytest.raises(InputError, match=r"'flat_vec'.*defines float ambient_occlusion\(vec3, vec3\) where the "
                                         r"hook is"):
        check_cases([_spec("ssao", name)])


def test_the_hook_left_open_is_the_one_the_effect_gives_its_variant(broken_variant):
    """A shading variant defines spot_radiance (the shadow hook is bound); a shadows variant the other."""
    shading_glsl = effect("shading").variant("blinn_phong").glsl
    name = broken_variant("shadows", Variant("brdf_as_shadows", shading_glsl))
    with pytest.raises(InputError, match="'brdf_as_shadows'.*float shadow_visibility"):
        check_cases([_spec("shadows", name)])


def test_options_are_typed_and_checked_by_the_effect(broken_variant):
    mipchain = effect("bloom").variant("mipchain")
    for options, message in (({"pipline": "pyramid"}, "unknown option 'pipline'.*pipeline"),
                             ({"pipeline": "pyramids"}, "'pyramids' is not one of 'gather', 'pyramid'"),
                             ({"pipeline": 1}, "option 'pipeline' must be a str")):
        name = broken_variant("bloom", dataclasses.replace(mipchain, name="typo", options=options))
        with pytest.raises(InputError, match=message):
            check_cases([_spec("bloom", name)])
    name = broken_variant("fur", dataclasses.replace(effect("fur").variant("shells"), name="fins_one",
                                                     options={"fins": 1}))
    with pytest.raises(InputError, match="fur/fins_one: option 'fins' must be a bool"):
        check_cases([_spec("fur", name)])


def test_a_pyramid_variants_glsl_under_the_gather_pipeline_misses_the_gather_hook(broken_variant):
    mipchain = effect("bloom").variant("mipchain")
    name = broken_variant("bloom", dataclasses.replace(mipchain, name="no_pipeline", options={}))
    with pytest.raises(InputError, match=r"'no_pipeline'.*does not define the hook `vec3 bloom\(ivec2 px\)`"):
        check_cases([_spec("bloom", name)])


def test_an_input_from_an_output_the_reference_does_not_declare_is_a_binding_error():
    dof = effect("dof")
    wrong = dataclasses.replace(dof, inputs={**dof.inputs, "isolated": {"color": FromReference("sharp"),
                                                                       "depth": FromReference("depth")}})
    with pytest.raises(InputError, match="input 'color' \\(isolated\\) is not an output of reference 'thinlens' "
                                         "\\(it declares color, pinhole, depth, coverage\\)"):
        wrong.check(dof.variant("physical"), compile=False)
    lit = dof.inputs["end_to_end"]["color"].product
    wrong = dataclasses.replace(dof, inputs={**dof.inputs, "end_to_end": {"color": FromRealtime(lit, "normal")}})
    with pytest.raises(InputError, match="output 'normal' of realtime product 'lit', which declares color, depth"):
        wrong.check(dof.variant("physical"), compile=False)
    wrong = dataclasses.replace(effect("ssao"), compared="occlusion")
    with pytest.raises(InputError, match="compared output 'occlusion' is not an output of reference 'ao'"):
        wrong.check(wrong.variant("gtao"), compile=False)


def test_every_effects_inputs_name_declared_outputs():
    from fxval.references import product

    for eff in effects().values():
        outputs = set(product(eff.reference).outputs)
        assert eff.compared in outputs
        for inputs in eff.inputs.values():
            for source in inputs.values():
                if isinstance(source, FromReference):
                    assert source.output in outputs, (eff.name, source)


def _project(tmp_path: Path, variants_toml: str) -> Path:
    (tmp_path / "pyproject.toml").write_text('[project]\nname = "p"\nversion = "0"\n\n'
                                             '[tool.fxval]\nvariants = ["fxval-variants.toml"]\n')
    (tmp_path / "fxval-variants.toml").write_text(variants_toml)
    return tmp_path


def test_a_users_toml_variant_declares_options_and_renders(tmp_path):
    from fxval.config import load_variant_file
    from fxval.effects import RealtimeRequest, register_variant, unregister_variant
    from fxval.scene import load_scene
    from fxval.scene.geometry import build_geometry

    (tmp_path / "mine.glsl").write_text((REALTIME / "bloom" / "mipchain.glsl").read_text())
    project = _project(tmp_path, '[[variants]]\neffect = "bloom"\nname = "my_pyramid"\nglsl = "mine.glsl"\n'
                                 '[variants.params.levels]\ndefault = 4\nminimum = 1\n'
                                 '[variants.options]\npipeline = "pyramid"\n')
    [(effect_name, variant, _)] = load_variant_file(project / "fxval-variants.toml")
    assert dict(variant.options) == {"pipeline": "pyramid"}
    register_variant(effect_name, variant)
    try:
        check_cases([_spec("bloom", "my_pyramid")])
        eff = effect("bloom")
        geometry = build_geometry(load_scene("calibration"))
        out = eff.render(RealtimeRequest(geometry, (32, 18), eff.variant("my_pyramid"), {"levels": 4},
                                         "end_to_end", (0, 1), effect_params=dict(eff.reference_params)))
        assert set(out.timings_ms) == {"bloom", "total"}  # its own pass; the lit frame it reads is shared
        [lit] = out.shared.values()
        assert lit["product"] == "lit" and set(lit["ms"]) == {"gbuffer", "shadow_maps", "lighting", "resolve", "total"}
    finally:
        unregister_variant("bloom", "my_pyramid")


def test_fxval_run_refuses_a_variant_missing_a_hook_before_anything_renders(tmp_path, monkeypatch, capsys):
    from fxval.cli import main

    (tmp_path / "mine.glsl").write_text("vec3 depth_of_feld(ivec2 px) { return vec3(0.0); }\n")
    project = _project(tmp_path, '[[variants]]\neffect = "dof"\nname = "typo"\nglsl = "mine.glsl"\n')
    cache = tmp_path / "cache"
    monkeypatch.chdir(project)
    monkeypatch.setenv("FXVAL_CACHE_DIR", str(cache))
    try:
        code = main(["run", "--effects", "dof", "--variants", "typo", "--res", "32x18", "--quiet",
                     "--out", str(tmp_path / "out")])
    finally:
        from fxval.effects import unregister_variant

        unregister_variant("dof", "typo")
    err = capsys.readouterr().err
    assert code == 2, err
    assert "variant 'typo'" in err and "vec3 depth_of_field(ivec2 px)" in err, err
    renders = [p for p in cache.rglob("*") if p.is_file() and "renders" in p.parts] if cache.exists() else []
    assert not renders and not (tmp_path / "out").exists()


@pytest.mark.parametrize(("text", "said"), [
    ('name = "x"\nsummary = "s"\ndefault_scene = "atrium"\nreference = "direct"\nmode = ["isolated"]\n',
     "unknown key 'mode'"),  # misspelt: 'modes'
    ('name = "x"\nsummary = "s"\nreference = "direct"\n', "missing key 'default_scene'"),
    ('name = "x"\nsummary = "s"\ndefault_scene = "atrium"\nreference = "direct"\nmodes = "isolated"\n',
     "'modes' must be a list of strings"),
    ('name = "x"\nsummary = "s"\ndefault_scene = "atrium"\nreference = "direct"\nsupersample = true\n',
     "'supersample' must be int"),
    ('name = "x"\nsummary = "s"\ndefault_scene = "atrium"\nreference = "direct"\nreference_params = {}\n',
     "'reference_params' is declared both here and in the effect's code"),
    ('name = "x"\nsummary = \n', "malformed TOML"),
])
def test_an_effect_toml_key_nobody_reads_or_of_the_wrong_type_names_file_and_key(tmp_path, text, said):
    from fxval.effects import Effect

    (tmp_path / "effect.toml").write_text(text)
    with pytest.raises(InputError) as err:
        Effect.declared(tmp_path, {}, lambda request: None, frames=lambda options: (), reference_params={"a": 1})
    assert str(tmp_path / "effect.toml") in str(err.value) and said in str(err.value)


def test_every_shipped_effect_is_declared_beside_its_code():
    for eff in effects().values():
        folder = eff.thresholds_file.parent
        assert (folder / "effect.toml").is_file() and folder.name == eff.name
