"""Built-in animation writers through the ``sdeform_write_animation`` hook (docs/animation.md).

======== ==============================================================================
suffix   written
======== ==============================================================================
.pc2     PC2 point cache (``point_cache.py``): float32 positions of every frame; the
         rest mesh is written beside it by ``Document.export_animation``
.glb     glTF 2.0 (``gltf.py``): the rest mesh with every attribute, one morph target
.gltf    per key (positions and normals) and an animation of their weights sampled at
         every frame; ``baked``: one position target per frame, each frame's weight 1
         at its own time
======== ==============================================================================

Any other suffix is left to the core, which writes a numbered mesh sequence.
"""

from __future__ import annotations

import os

import numpy as np

import sdeform
from sdeform import MeshError
from sdeform.fileio import write_atomically
from sdeform.io import MeshFormat

from .gltf import add_morph_animation, gltf_layout, mesh_gltf
from .mesh_files import gltf_normals
from .point_cache import write_pc2

#: Most frames a baked glTF holds (its weights grow as frames squared; use PC2 beyond).
MAX_BAKED_FRAMES = 1000


def gltf_animation(animation):
    """The GltfBuilder of the animation: the rest mesh, its morph targets and their weights' animation."""
    mesh = animation.mesh
    layout = gltf_layout(mesh)
    rest = mesh.vertices[layout.vertex].astype(np.float32)
    rest_normals = gltf_normals(mesh, layout)
    name = os.path.splitext(os.path.basename(mesh.name))[0] or "mesh"
    builder = mesh_gltf(layout, rest, rest_normals, name=name)
    base = rest.astype(np.float64)
    if animation.baked:
        if len(animation.frames) > MAX_BAKED_FRAMES:
            raise MeshError(f"a baked glTF holds at most {MAX_BAKED_FRAMES} frames, this animation has "
                            f"{len(animation.frames)}: export fewer frames, key morph targets, or a .pc2 cache")
        # positions only: normals per frame would double the file and, recomputed from the polygons,
        # cost more than the deformation (docs/animation.md)
        targets = [{"POSITION": positions[layout.vertex] - base} for positions in animation.frame_positions()]
        names = [f"frame {int(f)}" for f in animation.frames]
        times = animation.times
        weights = np.eye(len(times))
    else:
        targets = []
        for posed in animation.key_meshes():
            targets.append({"POSITION": posed.vertices[layout.vertex] - base,
                            "NORMAL": gltf_normals(posed, layout) - rest_normals})
        names = [f"key {t:g} s" for t in animation.key_times]
        inside = animation.key_times[(animation.key_times >= animation.times[0])
                                     & (animation.key_times <= animation.times[-1])]
        times = np.union1d(animation.times, inside)
        weights = animation.key_weights(times)
    add_morph_animation(builder, targets, names, times, weights, name=f"{name} poses")
    return builder


def _write_gltf(tmp: str, animation, binary: bool) -> None:
    builder = gltf_animation(animation)
    data = builder.glb() if binary else builder.gltf()
    with open(tmp, "wb") as stream:
        stream.write(data)


_WRITERS = {
    ".pc2": write_pc2,
    ".glb": lambda tmp, animation: _write_gltf(tmp, animation, True),
    ".gltf": lambda tmp, animation: _write_gltf(tmp, animation, False),
}


#: What ``sdeform plugins`` lists (through ``sdeform_animation_formats``).
FORMATS = [
    MeshFormat(".glb", read=False, write=True, description="binary glTF 2.0: a morph target per key (or per frame, "
                                                           "baked) and an animation of their weights"),
    MeshFormat(".gltf", read=False, write=True, description="glTF 2.0 text, the same, buffer embedded"),
    MeshFormat(".pc2", read=False, write=True, description="PC2 point cache of every frame (Blender's Mesh Cache), "
                                                           "with its rest mesh"),
]


@sdeform.hookimpl
def sdeform_animation_formats():
    return list(FORMATS)


@sdeform.hookimpl
def sdeform_write_animation(path, animation):
    """Write ``.pc2``, ``.glb`` or ``.gltf``; ``None`` for other suffixes."""
    path = os.fspath(path)
    writer = _WRITERS.get(os.path.splitext(path)[1].lower())
    if writer is None:
        return None
    write_atomically(path, lambda tmp: writer(tmp, animation), MeshError)
    return True
