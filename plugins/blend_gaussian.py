"""Built-in plugin blend_gaussian (being written; registers no component yet)."""
