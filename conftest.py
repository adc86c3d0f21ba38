"""Root conftest: keep pytest's doctest collection away from entry points that exit."""

collect_ignore = ["esn_fmu/__main__.py"]
