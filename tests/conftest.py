"""The suite's fixtures come from the shared test-support plugin (also used by benchmarks/)."""

pytest_plugins = ["sdeform_test_support"]
