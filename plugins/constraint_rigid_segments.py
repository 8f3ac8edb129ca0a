"""Built-in plugin constraint_rigid_segments (being written; registers no component yet)."""
