"""Built-in plugin source_skeleton (being written; registers no component yet)."""
