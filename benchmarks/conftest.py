"""Benchmarks share the test suite's support plugin: the shared meshes and their Loop subdivisions
(172,966 / 691,858 / 2,767,426 vertices), cached on disk between runs."""

pytest_plugins = ["sdeform_test_support"]
