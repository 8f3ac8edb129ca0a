"""Built-in plugin source_sketch (being written; registers no component yet)."""
