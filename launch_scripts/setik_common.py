"""Logic shared by the rclpy scripts in launch_scripts/ and the Cyclone DDS test peer in
tests/peer/: reading a setik waypoint file (the format of config/README.md) into poses, and
parsing the node's ~/events text ("kind key=value ...").

Pure Python (PyYAML only), so it runs with or without a ROS 2 installation.
"""

import math

import yaml


class WaypointError(ValueError):
    """A waypoint file that does not follow the format; the message names the field."""


def _vector(value, n, where):
    if not isinstance(value, (list, tuple)) or len(value) != n:
        raise WaypointError(f"{where}: expected a list of {n} numbers, got {value!r}")
    out = []
    for v in value:
        if not isinstance(v, (int, float)) or not math.isfinite(v):
            raise WaypointError(f"{where}: {v!r} is not a finite number")
        out.append(float(v))
    return out


def load_waypoints(path):
    """Return (frame, [(position[3], orientation_xyzw[4] or None, hold_s)]) from a waypoint file."""
    with open(path, encoding="utf-8") as f:
        doc = yaml.safe_load(f)
    return parse_waypoints(doc)


def parse_waypoints(doc):
    """As load_waypoints, from the parsed YAML document."""
    if not isinstance(doc, dict):
        raise WaypointError("a waypoint file is a mapping with frame and waypoints")
    frame = doc.get("frame", "")
    wps = doc.get("waypoints")
    if not isinstance(wps, list) or not wps:
        raise WaypointError("waypoints: give at least one waypoint")
    out = []
    for i, w in enumerate(wps):
        p = _vector(w.get("position"), 3, f"waypoints[{i}].position")
        o = w.get("orientation_xyzw")
        if o is not None:
            o = _vector(o, 4, f"waypoints[{i}].orientation_xyzw")
            norm = math.sqrt(sum(x * x for x in o))
            if norm < 1e-9:
                raise WaypointError(f"waypoints[{i}].orientation_xyzw: {o} is the zero quaternion")
            o = [x / norm for x in o]
        hold = float(w.get("hold_s", 0.0))
        out.append((p, o, hold))
    return frame, out


def fill_orientation(waypoints, current_xyzw):
    """Waypoints without orientation keep the orientation the path has when it gets there."""
    out = []
    last = list(current_xyzw)
    for p, o, hold in waypoints:
        if o is None:
            o = last
        last = o
        out.append((p, o, hold))
    return out


def parse_event(text):
    """'path_done rms_error_m=0.1 ...' -> ('path_done', {'rms_error_m': '0.1', ...})."""
    kind, _, rest = text.partition(" ")
    fields = {}
    for kv in rest.split():
        k, sep, v = kv.partition("=")
        if sep:
            fields[k] = v
    if kind == "goal_rejected":
        # The reason is free text: keep everything after "reason=".
        _, _, reason = text.partition("reason=")
        fields["reason"] = reason
    return kind, fields


def with_node_keys(text, keys):
    """A configuration's text with `keys` (indented YAML lines, e.g. "  output: joint_trajectory\n")
    added to its `node:` section, made if it has none (a YAML mapping may not repeat `node:`)."""
    keys = keys if keys.endswith("\n") else keys + "\n"
    if "\nnode:\n" in text:
        return text.replace("\nnode:\n", "\nnode:\n" + keys, 1)
    return text.rstrip("\n") + "\nnode:\n" + keys
