"""The Open3D desktop editor (``sdeform-editor``)."""
