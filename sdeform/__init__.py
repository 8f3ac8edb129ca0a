"""sdeform: pose raw 3D scans by sketching, linking and dragging curves.

The public API (docs/user-guide.md, Python API quick start)::

    mesh = sdeform.load_mesh("horse.ply")
    doc = sdeform.Document(mesh)
    ids = doc.add_handle("polyline", points=xyz)
    doc.move_control_points(ids[0], {2: (x, y, z)}, drag="drag-1")
    doc.positions
"""

from .camera import Camera, CameraError
from .curves import catmull_rom, catmull_rom_tangents, hermite_curve
from .document import Document
from .errors import (CommandError, ConstraintViolation, CurveError, HandleError, KeyframeError, MeshError,
                     PluginError, SdeformError, SessionError)
from .frames import FrameField
from .history import Command, CommandStack
from .io import load_mesh
from .keyframes import CurvePose, Pose
from .mesh import Mesh
from .pluginmanager import default_plugin_manager, get_plugin_manager, hookimpl
from .protocols import END, ROI, START, HandleSpec, Parameter, check_parameters
from .session import open_session
from .skeleton import Curve
from .state import DocumentState
from .version import __version__

__all__ = [
    "Camera", "CameraError", "Command", "CommandError", "CommandStack", "ConstraintViolation", "Curve",
    "CurveError", "CurvePose", "Document", "DocumentState", "END", "FrameField", "HandleError", "HandleSpec",
    "KeyframeError", "Mesh", "MeshError", "Pose", "Parameter", "PluginError", "ROI", "START", "SdeformError", "SessionError", "catmull_rom",
    "catmull_rom_tangents", "check_parameters", "default_plugin_manager", "get_plugin_manager", "hermite_curve",
    "hookimpl", "load_mesh", "open_session",
]
