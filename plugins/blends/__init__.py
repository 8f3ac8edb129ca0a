"""Blend schemes: how a linked curve end's motion fades over its side of the mesh."""
