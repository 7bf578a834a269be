import signal
from pathlib import Path

import pytest

pytest_plugins = ["pytester"]

# A user's project with its own pyproject.toml and [tool.fxval]; tests/test_plugin.py runs it as a user would.
collect_ignore = ["example_project"]


def pytest_configure(config):
    # A suite started in the background of a non-interactive shell inherits SIGINT ignored, and so would every
    # fxval it starts (an ignored signal stays ignored across exec): the Ctrl-C tests need fxval to hear SIGINT
    # as it does from a terminal.
    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)


def pytest_addoption(parser):
    parser.addoption("--fuzz-examples", type=int, default=None,
                     help="examples per fuzz test in tests/test_fuzz.py (default: a bounded number for the suite)")


@pytest.fixture(scope="module")
def browser():
    """Headless Chromium (fxval.browser.launch), one per test module that asks for it."""
    from playwright.sync_api import sync_playwright

    from fxval.browser import launch

    with sync_playwright() as p:
        b = launch(p)
        yield b
        b.close()


class BrokenVariants:
    """Deliberately broken variants, registered for one test and removed after it."""

    def __init__(self, folder: Path):
        self.folder = folder
        self.added: list[tuple[str, str]] = []

    def __call__(self, effect_name: str, variant):
        """Register ``variant`` (a :class:`fxval.effects.Variant`) under ``effect_name``; returns its name."""
        from fxval.effects import register_variant

        register_variant(effect_name, variant)
        self.added.append((effect_name, variant.name))
        return variant.name

    def edited(self, effect_name: str, base: str, name: str, edits: dict[str, str], params: tuple = ()) -> str:
        """Variant ``base``'s GLSL with each ``old: new`` edit made (each must match), as ``name``, with
        ``base``'s parameters and options and the further ``params`` (:class:`fxval.effects.Param`) that
        the edits declare."""
        from fxval.effects import Variant, effect

        declared = effect(effect_name).variant(base)
        source = Path(declared.glsl).read_text()
        for old, new in edits.items():
            assert old in source, f"{base}: no {old!r} to break"
            source = source.replace(old, new)
        path = self.folder / f"{name}.glsl"
        path.write_text(source)
        return self(effect_name, Variant(name, path, (*declared.params, *params), options=declared.options))

    def linear_distance_falloff(self) -> str:
        """shading's ``blinn_phong`` with a distance falloff of 1/d instead of the physical 1/d^2 (a common
        "artistic" falloff), normalised to agree with 1/d^2 at ``reference_distance`` (6 m), so only the
        shape of the falloff is wrong."""
        from fxval.effects import Param

        return self.edited("shading", "blinn_phong", "linear_distance_falloff", {
            "vec3 spot_radiance(": "uniform float reference_distance;  // metres\n\nvec3 spot_radiance(",
            # 1/d^2 -> 1/(d reference_distance): the irradiance times d / reference_distance
            "vec3 irradiance = spot_irradiance(s, L, l);":
                "vec3 irradiance = spot_irradiance(s, L, l) * length(L.position - s.position) / reference_distance;",
        }, (Param("reference_distance", 6.0, "where 1/d and 1/d^2 agree"),))

    @staticmethod
    def failures(case, effect_name: str, base: str) -> set[str]:
        """What ``case`` fails (metric names, from the structured failures) when judged by variant
        ``base``'s own bounds on the same scene, mode and resolution."""
        from fxval.testing import failed_metrics, judged_as

        return failed_metrics(judged_as(case, base, effect_name))

    def slip_failures(self, fxval_case, effect_name: str, base: str, slip: str, edits: dict, **case) -> set[str]:
        """What ``base`` with one deliberate slip (``edits`` of its GLSL, named ``slip``) fails under
        ``base``'s own bounds, rendered by ``fxval_case(effect_name, ..., **case)``."""
        name = self.edited(effect_name, base, f"{base}_{slip}", edits)
        return self.failures(fxval_case(effect_name, name, **case), effect_name, base)

    def remove(self):
        from fxval.effects import unregister_variant

        for effect_name, name in self.added:
            unregister_variant(effect_name, name)


@pytest.fixture()
def broken_variant(tmp_path):
    """``broken_variant(effect, Variant(...))`` registers a deliberately broken variant for one test;
    ``broken_variant.edited(effect, base, name, {old: new})`` derives one from a variant's GLSL, and
    ``broken_variant.failures(case, effect, base)`` names what it fails under ``base``'s thresholds."""
    variants = BrokenVariants(tmp_path)
    yield variants
    variants.remove()
