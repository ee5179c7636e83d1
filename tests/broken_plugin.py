"""A plugin module that cannot be imported: it needs a package that is not installed."""

import geosparse_test_package_that_does_not_exist  # noqa: F401


def make():
    return None
