"""One validation for the API, the commands and the session reader (docs/reliability.md, API and history).

Every value a Document accepts must be savable and reopen bit-identically,
and every value the reader refuses the API refuses first, with the same
message. So both check curves and states here: the Document after each
command is applied (before anything is deformed or recorded), the reader
after each history step it replays. Lengths are measured in radii of the
mesh's bounding sphere, so the limits do not depend on the mesh's unit.

The checks raise :class:`~sdeform.errors.CommandError`; the reader turns
them into :class:`~sdeform.errors.SessionError` naming the file and step.
"""

from __future__ import annotations

import math
import weakref
from numbers import Integral, Real
from typing import Any

import numpy as np

from .errors import CommandError, KeyframeError, PluginError, SdeformError, first_frame_in
from .keyframes import CurvePose, Pose
from .protocols import END, FIXED, ROI, START
from .skeleton import SCALE_AXES, Curve
from .state import DocumentState

__all__ = ["LIMITS", "MAX_DOCUMENT_BYTES", "MAX_ID", "check_curve", "check_drag", "check_index", "check_id",
           "check_keys", "check_label", "check_mesh_scale", "check_n_frames", "check_number", "check_state",
           "check_time", "check_transition", "document_bytes", "plugin_failure"]

#: Largest curve id (and next id - 1): exact in a float64, so every JSON or msgpack reader keeps it.
MAX_ID = 2**53 - 1
#: Frames per curve.
MIN_FRAMES, MAX_FRAMES = 2, 100_000
#: Ranges of a curve's values: far beyond any pose an artist makes, near enough that the
#: deformation stays finite. Control points lie within MAX_REACH bounding radii of the mesh's centre.
LIMITS = {"twist": (-1e6, 1e6), "roll": (-1e6, 1e6), "twist_spread": (1e-6, 1e6),
          "scale": (1e-6, 1e6), "scale_spread": (1e-6, 1e6)}
MAX_REACH = 1e6
#: Mesh coordinates (and bounding radius) in this range: squares and products of lengths stay finite.
MAX_COORDINATE, MIN_RADIUS = 1e100, 1e-100
#: Longest label, source name or drag token text.
MAX_TEXT = 1024
#: A document's estimated memory (curves' regions and the set-up of each curve the pose moves) past
#: which a command, or opening a session, is refused.
MAX_DOCUMENT_BYTES = 4 << 30
#: Bytes per mesh vertex of one curve's region, and of one posed curve's set-up (binding
#: features, sort order, group of each vertex, displacements).
REGION_BYTES_PER_VERTEX, SETUP_BYTES_PER_VERTEX = 1, 80

#: Key times are seconds in [0, MAX_TIME]; two keys are at least MIN_KEY_GAP apart (closer keys would
#: make the spline between them arbitrarily steep).
MAX_TIME, MIN_KEY_GAP = 1e6, 1e-6
#: Most keys a document holds.
MAX_KEYS = 100_000

_KINDS = ("surface", "skeleton")
_SCALARS = (bool, int, float, str, type(None))


# --------------------------------------------------------------------------- API arguments


def check_id(value, what: str = "curve id") -> int:
    """``value`` as a curve id: an integer (not a bool, float or string) in [1, MAX_ID]."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, Integral):
        raise CommandError(f"{what} must be an integer, got {value!r}")
    return int(value)


def check_index(value, n: int, what: str) -> int:
    """``value`` as an index in [0, n): an integer, not a bool, float or string."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, Integral):
        raise CommandError(f"{what} must be an integer, got {value!r}")
    i = int(value)
    if not 0 <= i < n:
        raise CommandError(f"{what} must be in 0..{n - 1}, got {i}")
    return i


def check_number(value, what: str) -> float:
    """``value`` as a finite float: a real number, not a bool or string."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, Real):
        raise CommandError(f"{what} must be a number, got {value!r}")
    number = float(value)
    if not math.isfinite(number):
        raise CommandError(f"{what} must be finite, got {number}")
    return number


def check_n_frames(value, what: str = "n_frames") -> int:
    """Frames per curve: an integer in [MIN_FRAMES, MAX_FRAMES]."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, Integral):
        raise CommandError(f"{what} must be an integer, got {value!r}")
    if not MIN_FRAMES <= int(value) <= MAX_FRAMES:
        raise CommandError(f"{what} must be in [{MIN_FRAMES}, {MAX_FRAMES}], got {int(value)}")
    return int(value)


def check_time(value, what: str = "key time") -> float:
    """A time in seconds: a finite real number in [0, MAX_TIME] (KeyframeError otherwise)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, Real):
        raise KeyframeError(f"{what} must be a number of seconds, got {value!r}")
    t = float(value)
    if not (math.isfinite(t) and 0.0 <= t <= MAX_TIME):
        raise KeyframeError(f"{what} must be a finite number of seconds in [0, {MAX_TIME:g}], got {t}")
    return t


def check_label(value, what: str = "label") -> str:
    """A label: text of at most MAX_TEXT characters."""
    if not isinstance(value, str):
        raise CommandError(f"{what} must be text, got {type(value).__name__}")
    if len(value) > MAX_TEXT:
        raise CommandError(f"{what} is longer than {MAX_TEXT} characters")
    return value


def check_drag(value) -> Any:
    """A drag token: None, text or an integer (what a session stores unchanged)."""
    if value is None:
        return None
    if isinstance(value, str):
        return check_label(value, "drag token")
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, Integral) or not -2**63 <= int(value) < 2**63:
        raise CommandError(f"drag token must be None, text or a 64-bit integer, got {value!r}")
    return int(value)


def check_mesh_scale(mesh) -> None:
    """A mesh the deformation can work on in any unit: coordinates below 1e100, radius above 1e-100."""
    vertices = mesh.vertices
    big = float(np.abs(vertices).max(initial=0.0))
    if not big <= MAX_COORDINATE:
        raise CommandError(f"mesh {mesh.name!r} has coordinates up to {big:g}, beyond {MAX_COORDINATE:g}; "
                           "rescale it")
    if not mesh.radius >= MIN_RADIUS:
        raise CommandError(f"mesh {mesh.name!r} has a bounding radius of {mesh.radius:g}, below {MIN_RADIUS:g}; "
                           "rescale it")


# --------------------------------------------------------------------------- curves and states


def _array(value, name: str, shape: tuple, where: str) -> np.ndarray:
    if not isinstance(value, np.ndarray) or value.dtype != np.float64:
        raise CommandError(f"{where}: {name} must be a float64 array")
    if value.shape != shape:
        raise CommandError(f"{where}: {name} has shape {value.shape}, expected {shape}")
    if not np.isfinite(value).all():
        raise CommandError(f"{where}: {name} must be finite")
    return value


def _in_range(value, name: str, where: str) -> None:
    """``value`` (a float, or an array of them) lies in ``LIMITS[name]``; CommandError naming it."""
    low, high = LIMITS[name]
    if type(value) is float:  # (np.min of a float costs 10 us: the roll is checked every drag event)
        smallest = largest = value
    elif np.size(value):
        smallest, largest = np.min(value), np.max(value)
    else:
        return
    if not (smallest >= low and largest <= high):
        unit = " radians" if name in ("twist", "roll") else ""
        raise CommandError(f"{where}: {name} must lie in [{low:g}, {high:g}]{unit}, "
                           f"got {float(smallest):g}..{float(largest):g}")


def _check_points(value, name: str, k: int, where: str, bounds) -> None:
    _array(value, name, (k, 3), where)
    centre, radius = bounds
    if k and np.abs(value - centre).max() > MAX_REACH * radius:
        raise CommandError(f"{where}: {name} lie more than {MAX_REACH:g} mesh radii from the mesh")


def _check_params(value, where: str, depth: int = 0) -> None:
    """A parameter value as freeze_params makes it: a scalar or a tuple of them, finite numbers."""
    if isinstance(value, tuple) and depth < 8:
        for v in value:
            _check_params(v, where, depth + 1)
        return
    if type(value) not in _SCALARS:
        raise CommandError(f"{where}: parameter values must be numbers, text, true/false or lists of them, "
                           f"got {type(value).__name__}")
    if type(value) is float and not math.isfinite(value):
        raise CommandError(f"{where}: parameter values must be finite, got {value}")
    if type(value) is int and not -2**63 <= value < 2**63:
        raise CommandError(f"{where}: parameter value {value} does not fit 64 bits")
    if type(value) is str and len(value) > MAX_TEXT:
        raise CommandError(f"{where}: a parameter's text is longer than {MAX_TEXT} characters")


def _check_setting(value, what: str, where: str, registry) -> None:
    """A (name, ((key, value), ...)) pair; an installed component's ``validate`` must give it back."""
    if not (isinstance(value, tuple) and len(value) == 2 and isinstance(value[0], str)
            and isinstance(value[1], tuple)
            and all(isinstance(p, tuple) and len(p) == 2 and isinstance(p[0], str) for p in value[1])):
        raise CommandError(f"{where}: {what} must be (name, ((key, value), ...))")
    name, params = value
    keys = [k for k, _ in params]
    if keys != sorted(set(keys)):
        raise CommandError(f"{where}: {what} {name!r} parameters must have unique keys in sorted order")
    for _, v in params:
        _check_params(v, f"{where}: {what} {name!r}")
    if registry is None or name not in registry:
        return
    component = registry.get(name)
    validate = getattr(component, "validate", None)
    if validate is None:
        return
    try:
        checked = validate(**dict(params))
    except SdeformError as exc:
        raise CommandError(f"{where}: {what} {name!r} refuses its parameters: {exc}") from None
    except Exception as exc:
        raise plugin_failure(exc, f"{registry.kind} {name!r}", registry.owners.get(name), "validate") from None
    for key, v in params:
        if not (isinstance(checked, dict) and key in checked and type(checked[key]) is type(v) and checked[key] == v):
            raise CommandError(f"{where}: {what} {name!r} parameter {key!r} is {v!r}, which its validate "
                               f"does not give back")


def check_curve(curve: Curve, n_vertices: int, bounds, components=None, previous: Curve | None = None) -> None:
    """Every field of ``curve`` is of its type, shape and range; CommandError naming the field.

    ``previous`` is the curve it replaces: fields it shares by identity were checked already.
    ``components`` (a :class:`~sdeform.pluginmanager.Components`) checks blend and constraint
    parameters with the installed components' own ``validate``.
    """
    if not isinstance(curve, Curve):
        raise CommandError(f"a document holds Curve objects, got {type(curve).__name__}")

    def fresh(name):
        return previous is None or getattr(previous, name) is not getattr(curve, name)

    cid = curve.id
    if isinstance(cid, bool) or not isinstance(cid, int) or not 1 <= cid <= MAX_ID:
        raise CommandError(f"curve id {cid!r} must be an integer in [1, {MAX_ID}]")
    where = f"curve {cid}"
    if curve.kind not in _KINDS:
        raise CommandError(f"{where}: kind must be 'surface' or 'skeleton', got {curve.kind!r}")
    if not isinstance(curve.source, str) or len(curve.source) > MAX_TEXT:
        raise CommandError(f"{where}: source must be a name of at most {MAX_TEXT} characters")
    k = curve.rest_control_points.shape[0] if isinstance(curve.rest_control_points, np.ndarray) else -1
    if k < 2:
        raise CommandError(f"{where}: needs at least 2 control points")
    if fresh("rest_control_points"):
        _check_points(curve.rest_control_points, "rest_control_points", k, where, bounds)
    if fresh("control_points"):
        _check_points(curve.control_points, "control_points", k, where, bounds)
    for name, shape in (("twist", (k,)), ("twist_spread", (k,)), ("scale", (k, len(SCALE_AXES))), ("scale_spread", (k,))):
        if fresh(name) or getattr(curve, name).shape != shape:
            _in_range(_array(getattr(curve, name), name, shape, where), name, where)
    if type(curve.roll) is not float or not math.isfinite(curve.roll):
        raise CommandError(f"{where}: roll must be a finite number")
    _in_range(curve.roll, "roll", where)
    check_n_frames(curve.n_frames, f"{where}: n_frames")
    if fresh("region"):
        region = curve.region
        if not isinstance(region, np.ndarray) or region.dtype != np.int8 or region.shape != (n_vertices,):
            raise CommandError(f"{where}: region must be (n,) int8 labels for the mesh's {n_vertices} vertices")
        if region.min(initial=0) < START or region.max(initial=0) > FIXED:
            raise CommandError(f"{where}: region labels must be {START}, {ROI}, {END} or {FIXED}")
        if not (region == ROI).any():
            raise CommandError(f"{where}: the region of interest is empty")
    if fresh("influence") and curve.influence is not None:
        inf = curve.influence
        if not isinstance(inf, np.ndarray) or inf.dtype != np.float64 or inf.shape != (n_vertices,):
            raise CommandError(f"{where}: influence must be (n,) float64 for the mesh's {n_vertices} vertices")
        if not (np.isfinite(inf).all() and inf.min(initial=0.0) >= 0.0 and inf.max(initial=0.0) <= 1.0):
            raise CommandError(f"{where}: influence must lie in [0, 1]")
    for name in ("posed_at", "held"):  # a curve made on a posed figure (absent on older curves)
        value = getattr(curve, name, None)
        if value is not None and fresh(name):
            _check_sparse(value, name, n_vertices, where, bounds if name == "posed_at" else None)
    if fresh("blend"):
        _check_setting(curve.blend, "blend scheme", where, components.blend_schemes if components else None)
    if fresh("constraints"):
        if not isinstance(curve.constraints, tuple):
            raise CommandError(f"{where}: constraints must be a tuple of (name, params) pairs")
        for entry in curve.constraints:
            _check_setting(entry, "constraint", where, components.constraints if components else None)
        names = [e[0] for e in curve.constraints]
        if names != sorted(set(names)):
            raise CommandError(f"{where}: constraints must have unique names in sorted order")


def _distinct(indices: np.ndarray, n_vertices: int) -> bool:
    """True if ``indices`` (all in [0, n_vertices)) has no repeat: marks in an (n,) mask, not a sort
    (a posed figure's offsets index most of the mesh)."""
    marks = np.zeros(n_vertices, dtype=bool)
    marks[indices] = True
    return int(np.count_nonzero(marks)) == indices.size


def _check_sparse(value, name: str, n_vertices: int, where: str, bounds) -> None:
    """(indices (a,) int64, values (a, 3) float64): distinct indices in range, finite values (positions
    within reach of the mesh when ``bounds`` is given)."""
    if not (isinstance(value, tuple) and len(value) == 2):
        raise CommandError(f"{where}: {name} must be (indices, values)")
    indices, values = value
    if not (isinstance(indices, np.ndarray) and indices.dtype == np.int64 and indices.ndim == 1):
        raise CommandError(f"{where}: {name} indices must be a (a,) int64 array")
    if indices.size and (indices.min() < 0 or indices.max() >= n_vertices or not _distinct(indices, n_vertices)):
        raise CommandError(f"{where}: {name} indices must be distinct vertices of the mesh")
    if bounds is None:
        _array(values, name, (indices.size, 3), where)
    else:
        _check_points(values, name, indices.size, where, bounds)


def check_keys(state: DocumentState, bounds) -> None:
    """Every key of ``state``: times in range and MIN_KEY_GAP apart, each curve's pose of its type,
    shape and range, and of the curve's number of control points while the curve exists."""
    keys = state.keys
    if len(keys) > MAX_KEYS:
        raise KeyframeError(f"a document holds at most {MAX_KEYS} keys, this one would hold {len(keys)}")
    times = list(keys)
    for t in times:
        if type(t) is not float:
            raise KeyframeError(f"key time {t!r} must be a float")
        check_time(t)
    if len(times) > 1:
        gaps = np.diff(times)
        if not (gaps >= MIN_KEY_GAP).all():
            i = int(np.argmin(gaps))
            raise KeyframeError(f"keys at {times[i]!r} and {times[i + 1]!r} s are closer than {MIN_KEY_GAP:g} s")
    for t, pose in keys.items():
        if not isinstance(pose, Pose):
            raise KeyframeError(f"the key at {t!r} s must hold a Pose, got {type(pose).__name__}")
        for cid in pose:
            _check_curve_pose(pose[cid], cid, f"the key at {t!r} s, curve {cid}", bounds,
                              state.curves.get(cid))


def _check_curve_pose(pose, cid, where: str, bounds, curve: Curve | None) -> None:
    if isinstance(cid, bool) or not isinstance(cid, int) or not 1 <= cid <= MAX_ID:
        raise KeyframeError(f"{where}: curve id must be an integer in [1, {MAX_ID}]")
    if not isinstance(pose, CurvePose):
        raise KeyframeError(f"{where}: must be a CurvePose, got {type(pose).__name__}")
    k = pose.control_points.shape[0] if pose.control_points.ndim == 2 else -1
    if k < 2:
        raise KeyframeError(f"{where}: needs at least 2 control points")
    if curve is not None and curve.n_points != k:
        raise KeyframeError(f"{where}: has {k} control points, the curve has {curve.n_points}")
    try:
        _check_points(pose.control_points, "control_points", k, where, bounds)
        for name, shape in (("twist", (k,)), ("twist_spread", (k,)), ("scale", (k, len(SCALE_AXES))), ("scale_spread", (k,))):
            _in_range(_array(getattr(pose, name), name, shape, where), name, where)
        if not math.isfinite(pose.roll):
            raise CommandError(f"{where}: roll must be a finite number")
        _in_range(pose.roll, "roll", where)
    except KeyframeError:
        raise
    except CommandError as exc:
        raise KeyframeError(str(exc)) from None


def check_state(state: DocumentState, bounds, components=None) -> None:
    """Every curve of a state, and its next id (see :func:`check_transition`)."""
    check_transition(None, state, bounds, components)


def check_transition(before: DocumentState | None, after: DocumentState, bounds, components=None) -> None:
    """The curves ``after`` holds that ``before`` did not (by identity) are valid, its next id in range,
    and the document it makes fits in MAX_DOCUMENT_BYTES."""
    if not isinstance(after, DocumentState):
        raise CommandError(f"a command must return a DocumentState, got {type(after).__name__}")
    if after.next_id > MAX_ID + 1:
        raise CommandError(f"curve ids are exhausted: the next id would be {after.next_id}, above {MAX_ID}")
    old = before.curves if before is not None else {}
    n = after.n_vertices
    posed = _LAST_COUNT[1] if before is not None and _LAST_COUNT[0] is before else None
    added = 0
    for cid, curve in after.curves.items():
        was = old.get(cid)
        if was is not curve:
            check_curve(curve, n, bounds, components, previous=was)
            added += was is None
            if posed is not None:
                posed += _posed(curve) - (was is not None and _posed(was))
    if posed is None:
        posed = sum(1 for c in after.curves.values() if _posed(c))
    elif len(old) + added > len(after.curves):  # some curves were removed
        posed -= sum(_posed(c) for cid, c in old.items() if cid not in after.curves)
    _LAST_COUNT[:] = [after, posed]
    if before is None or after.keys is not before.keys or (added and after.keys):
        check_keys(after, bounds)
    estimate = document_bytes(after, posed)
    if estimate > MAX_DOCUMENT_BYTES:
        raise CommandError(f"the document would need about {estimate / 2**30:.1f} GiB "
                           f"({len(after.curves)} curves on {n} vertices), more than the limit of "
                           f"{MAX_DOCUMENT_BYTES / 2**30:.0f} GiB")


#: The last state check_transition counted, and how many of its curves are posed (edited or
#: constrained): a replayed history of many curves is counted step by step, not curve by curve.
_LAST_COUNT: list = [None, 0]


def document_bytes(state: DocumentState, posed: int | None = None) -> int:
    """Estimated memory of a document in this state: every curve's region, and the set-up of every
    curve the pose moves (the deformer binds only those; docs/reliability.md). ``posed`` is the
    number of edited or constrained curves, if known."""
    n, curves = state.n_vertices, state.curves
    if posed is None:
        posed = sum(1 for c in curves.values() if _posed(c))
    linked = {j[0] for link in state.links for j in link}
    posed += sum(1 for cid in linked if cid in curves and not _posed(curves[cid]))
    return len(curves) * n * REGION_BYTES_PER_VERTEX + posed * n * SETUP_BYTES_PER_VERTEX


_POSED: "weakref.WeakKeyDictionary[Curve, bool]" = weakref.WeakKeyDictionary()


def _posed(curve: Curve) -> int:
    """1 if the deformer sets the curve up (it is edited or constrained), else 0; remembered per
    curve, which is immutable."""
    posed = _POSED.get(curve)
    if posed is None:
        posed = _POSED[curve] = int(bool(curve.constraints) or curve.is_edited)
    return posed


# --------------------------------------------------------------------------- plugin failures


def plugin_failure(exc: BaseException, component: str, plugin: str | None, hook: str) -> PluginError:
    """A PluginError naming the plugin, its component and the hook that raised ``exc``."""
    return PluginError(f"plugin {plugin or 'unknown'!r}: {component} failed in {hook}: "
                       f"{type(exc).__name__}: {exc}")


_HOOKS = ("create", "validate", "precompute", "tangents", "adjust_frames", "apply", "revert", "merge",
          "is_noop", "to_dict", "from_dict")


def component_culprit(exc: BaseException, components) -> tuple[str, str | None, str] | None:
    """(component, plugin, hook) of the outermost plugin component method in ``exc``'s traceback."""
    codes = {}
    for registry in (components.handle_sources, components.blend_schemes, components.constraints,
                     components.commands):
        for name in registry:
            item = registry.get(name)
            for hook in _HOOKS:
                fn = getattr(item, hook, None)
                fn = getattr(fn, "__func__", fn)
                code = getattr(fn, "__code__", None)
                if code is not None:
                    codes.setdefault(code, (f"{registry.kind} {name!r}", registry.owners.get(name), hook))
    return first_frame_in(exc, codes)
