"""Exporting a document's keyed animation: frames, the writers' view of it, numbered mesh sequences.

``Document.export_animation`` calls :func:`export_animation`, which samples the
keys' spline at the frames and hands an :class:`Animation` to the
``sdeform_write_animation`` hook (glTF with morph targets, PC2 point caches,
in ``sdeform_builtins.formats``); a mesh suffix no animation writer takes
(``.obj``, ``.ply``, ...) becomes a numbered sequence written through the
``sdeform_write_mesh`` hook, one file a frame. Like the session writer, this
module needs only the Document's public API, so it sits below it.
See docs/animation.md.
"""

from __future__ import annotations

import math
import os
import re
from numbers import Real
from typing import Callable, Iterator

import numpy as np

from .errors import KeyframeError, MeshError, SdeformError
from .fileio import file_path
from .io import MeshFormat, declared_formats, mesh_formats, write_mesh
from .keyframes import track_weights
from .validation import check_time

__all__ = ["Animation", "MAX_FPS", "MAX_EXPORT_FRAMES", "animation_formats", "export_animation", "frame_numbers",
           "sequence_paths"]

#: Highest frame rate an export takes, and most frames it writes.
MAX_FPS, MAX_EXPORT_FRAMES = 1000.0, 100_000

Progress = Callable[[int, int], None]


def animation_formats(plugin_manager=None) -> list[tuple[MeshFormat, str]]:
    """Every (format, plugin name) the plugins declare writing as an animation (``sdeform_animation_formats``)."""
    return declared_formats("sdeform_animation_formats", plugin_manager)


def frame_numbers(fps: float, start: float, end: float) -> np.ndarray:
    """(f,) int64 the frames in [start, end] seconds at ``fps``: frame k is at k / fps seconds.

    Bounds within 1e-9 of a frame's time count as on it (1.0 s at 24 fps is frame 24).
    """
    first = math.ceil(start * fps - 1e-9)
    last = math.floor(end * fps + 1e-9)
    return np.arange(first, last + 1, dtype=np.int64)


class Animation:
    """What an animation writer gets (the ``sdeform_write_animation`` hook).

    Attributes
    ----------
    mesh : the rest mesh (:class:`sdeform.Mesh`); every frame has its vertices, in its order.
    fps : frames per second.
    frames : (f,) int64 frame numbers; frame k is at ``k / fps`` seconds.
    times : (f,) float64 their times in seconds.
    key_times : (k,) float64 the times of every key, in order.
    baked : True for one morph target per frame instead of one per key (formats with morph targets).
    """

    def __init__(self, doc, frames: np.ndarray, fps: float, baked: bool, progress: Progress | None):
        self._doc = doc
        self.mesh = doc.mesh
        self.fps = float(fps)
        self.frames = frames
        self.times = frames / self.fps
        self.key_times = np.array(list(doc.keys), dtype=np.float64)
        self.baked = bool(baked)
        self._progress = progress

    def frame_positions(self) -> Iterator[np.ndarray]:
        """(n, 3) float64 deformed positions of each frame in turn (progress reported per frame)."""
        return self._each(self.times, self._doc.positions_at)

    def frame_meshes(self) -> Iterator:
        """The posed :class:`sdeform.Mesh` of each frame in turn, attributes kept and normals carried
        through the pose (progress reported per frame)."""
        return self._each(self.times, self._doc.mesh_at)

    def key_meshes(self) -> Iterator:
        """The posed :class:`sdeform.Mesh` at each key in turn (progress reported per key)."""
        return self._each(self.key_times, self._doc.mesh_at)

    def _each(self, times: np.ndarray, evaluate) -> Iterator:
        total = len(times)
        if self._progress is not None:
            self._progress(0, total)
        for i, t in enumerate(times):
            yield evaluate(float(t))
            if self._progress is not None:
                self._progress(i + 1, total)

    def key_weights(self, times=None) -> np.ndarray:
        """(len(times), k) each key's share in the spline at ``times`` (default: the frames): the weights
        of per-key morph targets that follow the keys' timing (they sum to 1, one-hot at a key)."""
        times = self.times if times is None else np.asarray(times, dtype=np.float64)
        return np.stack([track_weights(self.key_times, float(t)) for t in times]) if len(times) else \
            np.zeros((0, len(self.key_times)))


def sequence_paths(path: str, frames: np.ndarray) -> list[str]:
    """One path per frame: a run of ``#`` in the file name is replaced by the zero-padded frame number
    (``pose_####.obj`` -> ``pose_0024.obj``), else ``_0024`` goes before the suffix."""
    folder, name = os.path.split(path)
    runs = list(re.finditer(r"#+", name))
    if runs:
        run = runs[-1]
        width = len(run.group())
        names = [name[:run.start()] + f"{f:0{width}d}" + name[run.end():] for f in frames]
    else:
        stem, suffix = os.path.splitext(name)
        names = [f"{stem}_{f:04d}{suffix}" for f in frames]
    return [os.path.join(folder, n) for n in names]


def _check_fps(fps) -> float:
    if isinstance(fps, (bool, np.bool_)) or not isinstance(fps, Real) or not (0 < float(fps) <= MAX_FPS):
        raise KeyframeError(f"fps must be a number of frames per second in (0, {MAX_FPS:g}], got {fps!r}")
    return float(fps)


def export_animation(doc, path, fps=24, start=None, end=None, baked: bool = False, rest_path=None,
                     progress: Progress | None = None) -> list[str]:
    """Write ``doc``'s keyed animation to ``path``; return the paths written (see
    :meth:`sdeform.Document.export_animation`).

    Everything is checked before anything is written: the keys (at least
    one), fps, the range (default from 0 to the last key), the frame count
    (at most MAX_EXPORT_FRAMES). Each file is written atomically (a failure
    leaves an existing file as it was); a sequence that fails part-way keeps
    the frames already written.
    """
    path = file_path(path, MeshError)
    if not doc.keys:
        raise KeyframeError("the document has no keys to export: set some with set_key(time)")
    fps = _check_fps(fps)
    start = 0.0 if start is None else check_time(start, "start time")
    end = max(doc.keys) if end is None else check_time(end, "end time")
    if end < start:
        raise KeyframeError(f"the end time {end:g} s is before the start time {start:g} s")
    if not isinstance(baked, bool):
        raise KeyframeError(f"baked must be True or False, got {baked!r}")
    if progress is not None and not callable(progress):
        raise KeyframeError(f"progress must be a callable progress(done, total), got {progress!r}")
    frames = frame_numbers(fps, start, end)
    if frames.size == 0:
        raise KeyframeError(f"no frame at {fps:g} fps lies between {start:g} and {end:g} s")
    if frames.size > MAX_EXPORT_FRAMES:
        raise KeyframeError(f"{frames.size} frames from {start:g} to {end:g} s at {fps:g} fps; an export writes "
                            f"at most {MAX_EXPORT_FRAMES}")
    animation = Animation(doc, frames, fps, baked, progress)
    suffix = os.path.splitext(path)[1].lower()
    written = [path]
    if suffix == ".pc2":
        rest = file_path(rest_path, MeshError) if rest_path is not None else os.path.splitext(path)[0] + ".obj"
        if os.path.abspath(rest) == os.path.abspath(path):
            raise MeshError(f"{rest}: the rest mesh cannot be written over the point cache")
        written.append(rest)
    elif rest_path is not None:
        raise MeshError(f"{path}: a rest mesh is written only beside a .pc2 point cache")
    pm = doc.plugin_manager
    try:
        done = pm.hook.sdeform_write_animation(path=path, animation=animation)
    except SdeformError:
        raise
    except Exception as exc:
        raise MeshError(f"{path}: the animation writer failed: {type(exc).__name__}: {exc}") from exc
    if done:
        if suffix == ".pc2":
            write_mesh(pm, written[1], doc.mesh)
        return written
    sequences = [fmt.suffix.lower() for fmt, _ in mesh_formats(pm) if fmt.write]
    if suffix not in sequences:
        animations = sorted({fmt.suffix.lower() for fmt, _ in animation_formats(pm)})
        raise MeshError(f"{path}: export_animation writes an animation ({', '.join(animations) or 'none installed'}) "
                        f"or a numbered sequence of {', '.join(sorted(set(sequences) - set(animations)))} meshes, "
                        f"not {suffix or 'no suffix'!r}")
    paths = sequence_paths(path, frames)
    for target, mesh in zip(paths, animation.frame_meshes()):
        write_mesh(pm, target, mesh)
    return paths
