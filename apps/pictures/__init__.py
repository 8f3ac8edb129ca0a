"""Pictures: offscreen images of meshes, curves and lines, drawn on the CPU (never hangs)."""
