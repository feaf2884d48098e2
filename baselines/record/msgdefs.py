"""The ROS 2 message definitions a recording uses, as ``.msg`` text (no ROS installation).

Fields as in ROS 2 Humble and Jazzy (the two agree on every type here;
``tests/baselines/record/test_bag.py`` checks each against the standard definitions
of ``rosbags``' type stores). :func:`msgdef` gives a type's text with its
dependencies appended, in the layout ``ros2 bag record`` writes into an MCAP
schema (each dependency after a line of 80 ``=`` and ``MSG: pkg/Type``), and
:func:`interface_name` the schema's name (``pkg/msg/Type``).
"""

from __future__ import annotations

import re

#: Package-qualified type -> its fields (and constants), one per line.
DEFINITIONS: dict[str, str] = {
    "builtin_interfaces/Time": "int32 sec\nuint32 nanosec",
    "builtin_interfaces/Duration": "int32 sec\nuint32 nanosec",
    "std_msgs/Header": "builtin_interfaces/Time stamp\nstring frame_id",
    "std_msgs/ColorRGBA": "float32 r\nfloat32 g\nfloat32 b\nfloat32 a",
    "std_msgs/Float64": "float64 data",
    "std_msgs/String": "string data",
    "rosgraph_msgs/Clock": "builtin_interfaces/Time clock",
    "geometry_msgs/Vector3": "float64 x\nfloat64 y\nfloat64 z",
    "geometry_msgs/Point": "float64 x\nfloat64 y\nfloat64 z",
    "geometry_msgs/Quaternion": "float64 x\nfloat64 y\nfloat64 z\nfloat64 w",
    "geometry_msgs/Pose": "geometry_msgs/Point position\ngeometry_msgs/Quaternion orientation",
    "geometry_msgs/PoseStamped": "std_msgs/Header header\ngeometry_msgs/Pose pose",
    "geometry_msgs/Twist": "geometry_msgs/Vector3 linear\ngeometry_msgs/Vector3 angular",
    "geometry_msgs/TwistStamped": "std_msgs/Header header\ngeometry_msgs/Twist twist",
    "geometry_msgs/Wrench": "geometry_msgs/Vector3 force\ngeometry_msgs/Vector3 torque",
    "geometry_msgs/WrenchStamped": "std_msgs/Header header\ngeometry_msgs/Wrench wrench",
    "geometry_msgs/Transform": "geometry_msgs/Vector3 translation\ngeometry_msgs/Quaternion rotation",
    "geometry_msgs/TransformStamped": ("std_msgs/Header header\nstring child_frame_id\n"
                                       "geometry_msgs/Transform transform"),
    "tf2_msgs/TFMessage": "geometry_msgs/TransformStamped[] transforms",
    "sensor_msgs/Image": ("std_msgs/Header header\nuint32 height\nuint32 width\nstring encoding\n"
                          "uint8 is_bigendian\nuint32 step\nuint8[] data"),
    "sensor_msgs/RegionOfInterest": ("uint32 x_offset\nuint32 y_offset\nuint32 height\n"
                                     "uint32 width\nbool do_rectify"),
    "sensor_msgs/CameraInfo": ("std_msgs/Header header\nuint32 height\nuint32 width\n"
                               "string distortion_model\nfloat64[] d\nfloat64[9] k\nfloat64[9] r\n"
                               "float64[12] p\nuint32 binning_x\nuint32 binning_y\n"
                               "sensor_msgs/RegionOfInterest roi"),
    "sensor_msgs/CompressedImage": "std_msgs/Header header\nstring format\nuint8[] data",
    "visualization_msgs/UVCoordinate": "float32 u\nfloat32 v",
    "visualization_msgs/MeshFile": "string filename\nuint8[] data",
    "visualization_msgs/Marker": (
        "int32 ARROW=0\nint32 CUBE=1\nint32 SPHERE=2\nint32 CYLINDER=3\nint32 LINE_STRIP=4\n"
        "int32 LINE_LIST=5\nint32 CUBE_LIST=6\nint32 SPHERE_LIST=7\nint32 POINTS=8\n"
        "int32 TEXT_VIEW_FACING=9\nint32 MESH_RESOURCE=10\nint32 TRIANGLE_LIST=11\n"
        "int32 ADD=0\nint32 MODIFY=0\nint32 DELETE=2\nint32 DELETEALL=3\n"
        "std_msgs/Header header\nstring ns\nint32 id\nint32 type\nint32 action\n"
        "geometry_msgs/Pose pose\ngeometry_msgs/Vector3 scale\nstd_msgs/ColorRGBA color\n"
        "builtin_interfaces/Duration lifetime\nbool frame_locked\ngeometry_msgs/Point[] points\n"
        "std_msgs/ColorRGBA[] colors\nstring texture_resource\n"
        "sensor_msgs/CompressedImage texture\nvisualization_msgs/UVCoordinate[] uv_coordinates\n"
        "string text\nstring mesh_resource\nvisualization_msgs/MeshFile mesh_file\n"
        "bool mesh_use_embedded_materials"),
    "visualization_msgs/MarkerArray": "visualization_msgs/Marker[] markers",
    "visualization_msgs/ImageMarker": (
        "int32 CIRCLE=0\nint32 LINE_STRIP=1\nint32 LINE_LIST=2\nint32 POLYGON=3\nint32 POINTS=4\n"
        "int32 ADD=0\nint32 REMOVE=1\n"
        "std_msgs/Header header\nstring ns\nint32 id\nint32 type\nint32 action\n"
        "geometry_msgs/Point position\nfloat32 scale\nstd_msgs/ColorRGBA outline_color\n"
        "uint8 filled\nstd_msgs/ColorRGBA fill_color\nbuiltin_interfaces/Duration lifetime\n"
        "geometry_msgs/Point[] points\nstd_msgs/ColorRGBA[] outline_colors"),
    "diagnostic_msgs/KeyValue": "string key\nstring value",
    "diagnostic_msgs/DiagnosticStatus": (
        "byte OK=0\nbyte WARN=1\nbyte ERROR=2\nbyte STALE=3\n"
        "byte level\nstring name\nstring message\nstring hardware_id\n"
        "diagnostic_msgs/KeyValue[] values"),
    "diagnostic_msgs/DiagnosticArray": ("std_msgs/Header header\n"
                                        "diagnostic_msgs/DiagnosticStatus[] status"),
}

_SEPARATOR = "=" * 80


def dependencies(name: str) -> list[str]:
    """The message types ``name``'s fields use, recursively, in first-use order."""
    if name not in DEFINITIONS:
        raise ValueError(f"unknown message type {name!r}; known: {sorted(DEFINITIONS)}")
    seen: list[str] = []

    def visit(type_name: str) -> None:
        for line in DEFINITIONS[type_name].splitlines():
            field_type = re.sub(r"\[\d*\]$", "", line.split()[0])
            if "/" in field_type and field_type not in seen:
                seen.append(field_type)
                visit(field_type)

    visit(name)
    return seen


def interface_name(name: str) -> str:
    """The ROS 2 interface name of ``pkg/Type``: ``pkg/msg/Type`` (an MCAP schema's name)."""
    pkg, _, msg = name.partition("/")
    return f"{pkg}/msg/{msg}"


def msgdef(name: str) -> str:
    """The schema text of ``name`` (``pkg/Type``): its definition, then each dependency's."""
    parts = [DEFINITIONS[name]] if name in DEFINITIONS else []
    for dep in dependencies(name):
        parts.append(f"{_SEPARATOR}\nMSG: {dep}\n{DEFINITIONS[dep]}")
    return "\n".join(parts) + "\n"
