pytest_plugins = ["pytester"]

# A user's project with its own pyproject.toml and [tool.fxval]; tests/test_plugin.py runs it as a user would.
collect_ignore = ["example_project"]
