"""Test-suite configuration: property-based tests are derandomized (a fixed, reproducible set of
examples per test) so that CI runs the same examples every time; explore new ones deliberately with
``pytest --hypothesis-profile=explore``."""

from hypothesis import settings

settings.register_profile("ci", derandomize=True, deadline=None, print_blob=True)
settings.register_profile("explore", deadline=None, print_blob=True)
settings.load_profile("ci")
