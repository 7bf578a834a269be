"""A run's references in this process: a reference and its noise-floor twin render with one preparation
of the product's scene (building a large scene's Mitsuba scene costs seconds), to the same image as each
rendered on its own, and the preparation is not held once the last of them is rendered."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from fxval.cache import RenderCache
from fxval.references import InProcess, product, render_reference, submit_reference
from fxval.scene import load_scene
from fxval.scene.geometry import build_geometry

RES = (48, 27)
SPP = 32  # two passes of 16: the second pass reuses what the first prepared


@pytest.mark.parametrize("name", ["ao", "thinlens"])  # both compute pinhole AOVs once per reference
def test_a_reference_and_its_twin_share_one_preparation_and_render_as_each_alone(tmp_path, name):
    atrium = build_geometry(load_scene("atrium"))
    prod = product(name)
    prepared = []

    def prepare(job):
        prepared.append(job)
        return prod.prepare(job)

    counted = dataclasses.replace(prod, prepare=prepare)
    engine = InProcess()
    started = [submit_reference(counted, atrium, RES, spp=SPP, seed=seed, cache=RenderCache(tmp_path / "shared"),
                                engine=engine) for seed in (0, 1)]
    together = [p.result().images for p in started]
    assert len(prepared) == 1
    for seed, images in zip((0, 1), together):
        alone = render_reference(prod, atrium, RES, spp=SPP, seed=seed, cache=RenderCache(tmp_path / f"alone{seed}"))
        assert set(alone.images) == set(images)
        for output, image in images.items():
            # Dr.Jit's threads add a pass's samples into the image block in no fixed order: two renders of
            # one seed differ by an ulp in a few pixels, so equal to float32 rounding is the same render.
            np.testing.assert_allclose(image, alone.images[output], rtol=1e-6, atol=1e-9,
                                       err_msg=f"{name} seed {seed}: {output}")
    assert not np.array_equal(together[0][prod.outputs[0]], together[1][prod.outputs[0]])  # two seeds
    # The last of them rendered, its preparation went: a later reference of the same scene prepares again.
    render_reference(counted, atrium, RES, spp=16, seed=2, cache=RenderCache(tmp_path / "later"), engine=engine)
    assert len(prepared) == 2


def test_a_products_own_scene_renders_the_pinhole_view_and_aovs_as_a_scene_of_their_own_would():
    """thinlens and ao render their pinhole image and AOVs in the scene they prepared (another sensor, the
    AOV integrator) instead of loading one scene per image: the same images, one copy of the scene."""
    from fxval.mitsuba_env import mitsuba
    from fxval.mitsuba_scene import render_aovs, scene_dict, sensor_dict
    from fxval.reference.direct import INTEGRATOR, register

    mi = mitsuba()
    register()
    atrium = build_geometry(load_scene("atrium"))
    integrator = {"type": INTEGRATOR, "shadows": True}
    lens = mi.load_dict(scene_dict(atrium, RES, seed=0, integrator=integrator, thin_lens=True))
    pinhole = mi.load_dict(sensor_dict(atrium, RES, seed=0))
    own = mi.load_dict(scene_dict(atrium, RES, seed=0, integrator=integrator))
    through = np.array(mi.render(lens, sensor=pinhole, spp=16, seed=3))
    np.testing.assert_allclose(through, np.array(mi.render(own, spp=16, seed=3)), rtol=1e-6, atol=1e-9)
    assert not np.allclose(through, np.array(mi.render(lens, spp=16, seed=3)))  # the lens view is another
    shared = render_aovs(atrium, RES, spp=16, seed=3, scene=lens)
    alone = render_aovs(atrium, RES, spp=16, seed=3)
    assert set(shared) == set(alone)
    for name, image in alone.items():
        np.testing.assert_allclose(shared[name], image, rtol=1e-6, atol=1e-9, err_msg=name)
    assert shared["coverage"].mean() > 0.5
