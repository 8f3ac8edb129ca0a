"""Built-in plugin source_suggestive_contours (being written; registers no component yet)."""
