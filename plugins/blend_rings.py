"""Built-in plugin blend_rings (being written; registers no component yet)."""
