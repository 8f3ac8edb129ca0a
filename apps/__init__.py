"""sdeform's applications: the ``sdeform`` command line and the desktop editor."""
