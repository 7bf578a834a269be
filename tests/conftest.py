import pytest

pytest_plugins = ["pytester"]

# A user's project with its own pyproject.toml and [tool.fxval]; tests/test_plugin.py runs it as a user would.
collect_ignore = ["example_project"]


@pytest.fixture()
def broken_variant():
    """``broken_variant(effect, Variant(...))`` registers a deliberately broken variant for one test."""
    from fxval.effects import register_variant, unregister_variant

    added = []

    def add(effect_name: str, variant):
        register_variant(effect_name, variant)
        added.append((effect_name, variant.name))
        return variant.name

    yield add
    for effect_name, name in added:
        unregister_variant(effect_name, name)
