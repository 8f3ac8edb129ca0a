"""sdeform's built-in plugins, registered through the ``sdeform`` entry-point group."""
