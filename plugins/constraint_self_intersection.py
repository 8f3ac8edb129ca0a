"""Built-in plugin constraint_self_intersection (being written; registers no component yet)."""
