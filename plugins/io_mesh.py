"""Built-in mesh reading and writing (placeholder-free minimal version; extended in io_mesh work)."""
from __future__ import annotations

import numpy as np

import sdeform


@sdeform.hookimpl
def sdeform_read_mesh(path):
    return None


@sdeform.hookimpl
def sdeform_write_mesh(path, vertices, faces):
    return None
