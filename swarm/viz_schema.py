"""The JSON Schemas of the Foxglove channels of a recording (`/viz/scene`, `/viz/metrics`).

`foxglove.SceneUpdate` is exactly the schema that @foxglove/schemas 2.1.0 ships
(tests/test_mcap_node.py compares the two); Foxglove recognises the channel by that name.
It is built from its parts because every primitive repeats Pose, Vector3 and Color inline.
"""

from __future__ import annotations

SCENE, METRICS = "/viz/scene", "/viz/metrics"

def _num(desc):
    return {"type": "number", "description": desc}


def _obj(title, desc, props):
    return {"title": title, "description": desc, "type": "object", "properties": props,
            "required": list(props)}


def _arr(items, desc):
    return {"type": "array", "items": items, "description": desc}


def _time(title, desc, sec_min=True):
    sec = {"type": "integer", "minimum": 0} if sec_min else {"type": "integer"}
    return {"type": "object", "title": title, "properties": {
        "sec": sec, "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999}},
        "description": desc}


def _enum(title, desc, options):
    return {"title": title, "description": desc,
            "oneOf": [{"title": n, "const": i, "description": d} for i, (n, d) in enumerate(options)]}


def _vec3(desc):
    return _obj("foxglove.Vector3", desc, {c: _num(f"{c} component") for c in "xyz"})


def _pose(desc):
    return _obj("foxglove.Pose", desc, {
        "position": _vec3("Point denoting position in 3D space"),
        "orientation": _obj("foxglove.Quaternion", "Quaternion denoting orientation in 3D space",
                            {c: _num(f"{c} value") for c in "xyzw"})})


def _color(desc):
    names = ("Red", "Green", "Blue", "Alpha")
    return _obj("foxglove.Color", desc,
                {c: _num(f"{n} value between 0 and 1") for c, n in zip("rgba", names, strict=True)})


def _points(desc):
    return _arr(_obj("foxglove.Point3", "A point representing a position in 3D space",
                     {c: _num(f"{c} coordinate position") for c in "xyz"}), desc)


_INDICES = ("Indices into the `points` and `colors` attribute arrays, which can be used to avoid "
            "duplicating attribute data.\n\nIf omitted or empty, indexing will not be used. This "
            "default behavior is equivalent to specifying [0, 1, ..., N-1] for the indices (where "
            "N is the number of `points` provided).")
_SCALE_INV = ("Indicates whether `{}` is a fixed size in screen pixels (true), or specified in "
              "world coordinates and scales with distance from the camera (false)")

_ENTITY = ("A visual element in a 3D scene. An entity may be composed of multiple primitives which "
           "all share the same frame of reference.")
_LIFETIME = ("Length of time (relative to `timestamp`) after which the entity should be automatically "
             "removed. Zero value indicates the entity should remain visible until it is replaced or "
             "deleted.")
_MEDIA = ("[Media type](https://developer.mozilla.org/en-US/docs/Web/HTTP/Basics_of_HTTP/MIME_types) "
          "of embedded model (e.g. `model/gltf-binary`). Required if `data` is provided instead of "
          "`url`. Overrides the inferred media type if `url` is provided.")
_DATA = ("Embedded model. One of `url` or `data` should be non-empty. If `data` is non-empty, "
         "`media_type` must be set to indicate the type of the data.")


def _primitive(name, desc, props):
    return _obj(f"foxglove.{name}Primitive", desc, props)


def _shape(name, what, desc, size_desc):
    return _primitive(name, desc, {
        "pose": _pose(f"Position of the center of the {what} and orientation of the {what}"),
        "size": _vec3(size_desc), "color": _color(f"Color of the {what}")})


def _scene_update_schema() -> dict:
    idx = _arr({"type": "integer", "minimum": 0}, _INDICES)
    per_color = _color("A color in RGBA format")
    cylinder = _primitive("Cylinder", "A primitive representing a cylinder, elliptic cylinder, or "
                                      "truncated cone", {
        "pose": _pose("Position of the center of the cylinder and orientation of the cylinder. "
                      "The flat face(s) are perpendicular to the z-axis."),
        "size": _vec3("Size of the cylinder's bounding box"),
        "bottom_scale": _num("0-1, ratio of the diameter of the cylinder's bottom face (min z) "
                             "to the bottom of the bounding box"),
        "top_scale": _num("0-1, ratio of the diameter of the cylinder's top face (max z) to the "
                          "top of the bounding box"),
        "color": _color("Color of the cylinder")})
    entity = _obj("foxglove.SceneEntity", _ENTITY, {
        "timestamp": _time("time", "Timestamp of the entity"),
        "frame_id": {"type": "string", "description": "Frame of reference"},
        "id": {"type": "string", "description": "Identifier for the entity. A entity will replace any "
                                                "prior entity on the same topic with the same `id`."},
        "lifetime": _time("duration", _LIFETIME, sec_min=False),
        "frame_locked": {"type": "boolean", "description": "Whether the entity should keep its location in "
                                                           "the fixed frame (false) or follow the frame "
                                                           "specified in `frame_id` as it moves relative "
                                                           "to the fixed frame (true)"},
        "metadata": _arr(_obj("foxglove.KeyValuePair", "A key with its associated value", {
            "key": {"type": "string", "description": "Key"},
            "value": {"type": "string", "description": "Value"}}),
            "Additional user-provided metadata associated with the entity. Keys must be unique."),
        "arrows": _arr(_primitive("Arrow", "A primitive representing an arrow", {
            "pose": _pose("Position of the arrow's tail and orientation of the arrow. Identity orientation "
                          "means the arrow points in the +x direction."),
            "shaft_length": _num("Length of the arrow shaft"),
            "shaft_diameter": _num("Diameter of the arrow shaft"),
            "head_length": _num("Length of the arrow head"),
            "head_diameter": _num("Diameter of the arrow head"),
            "color": _color("Color of the arrow")}), "Arrow primitives"),
        "cubes": _arr(_shape("Cube", "cube", "A primitive representing a cube or rectangular prism",
                             "Size of the cube along each axis"), "Cube primitives"),
        "spheres": _arr(_shape("Sphere", "sphere", "A primitive representing a sphere or ellipsoid",
                               "Size (diameter) of the sphere along each axis"), "Sphere primitives"),
        "cylinders": _arr(cylinder, "Cylinder primitives"),
        "lines": _arr(_primitive("Line", "A primitive representing a series of points connected by lines", {
            "type": _enum("foxglove.LineType", "Drawing primitive to use for lines", [
                ("LINE_STRIP", "Connected line segments: 0-1, 1-2, ..., (n-1)-n"),
                ("LINE_LOOP", "Closed polygon: 0-1, 1-2, ..., (n-1)-n, n-0"),
                ("LINE_LIST", "Individual line segments: 0-1, 2-3, 4-5, ...")]),
            "pose": _pose("Origin of lines relative to reference frame"),
            "thickness": _num("Line thickness"),
            "scale_invariant": {"type": "boolean", "description": _SCALE_INV.format("thickness")},
            "points": _points("Points along the line"),
            "color": _color("Solid color to use for the whole line. Ignored if `colors` is non-empty."),
            "colors": _arr(per_color, "Per-point colors (if non-empty, must have the same length as "
                                      "`points`)."),
            "indices": idx}), "Line primitives"),
        "triangles": _arr(_primitive("TriangleList", "A primitive representing a set of triangles or a "
                                                     "surface tiled by triangles", {
            "pose": _pose("Origin of triangles relative to reference frame"),
            "points": _points("Vertices to use for triangles, interpreted as a list of triples (0-1-2, "
                              "3-4-5, ...)"),
            "color": _color("Solid color to use for the whole shape. Ignored if `colors` is non-empty."),
            "colors": _arr(per_color, "Per-vertex colors (if specified, must have the same length as "
                                      "`points`)."),
            "indices": idx}), "Triangle list primitives"),
        "texts": _arr(_primitive("Text", "A primitive representing a text label", {
            "pose": _pose("Position of the center of the text box and orientation of the text. Identity "
                          "orientation means the text is oriented in the xy-plane and flows from -x to +x."),
            "billboard": {"type": "boolean", "description": "Whether the text should respect "
                                                            "`pose.orientation` (false) or always face the "
                                                            "camera (true)"},
            "font_size": _num("Font size (height of one line of text)"),
            "scale_invariant": {"type": "boolean", "description": _SCALE_INV.format("font_size")},
            "color": _color("Color of the text"),
            "text": {"type": "string", "description": "Text"}}), "Text primitives"),
        "models": _arr(_primitive("Model", "A primitive representing a 3D model file loaded from an "
                                           "external URL or embedded data", {
            "pose": _pose("Origin of model relative to reference frame"),
            "scale": _vec3("Scale factor to apply to the model along each axis"),
            "color": _color("Solid color to use for the whole model if `override_color` is true."),
            "override_color": {"type": "boolean", "description": "Whether to use the color specified in "
                                                                 "`color` instead of any materials "
                                                                 "embedded in the original model."},
            "url": {"type": "string", "description": "URL pointing to model file. One of `url` or `data` "
                                                     "should be non-empty."},
            "media_type": {"type": "string", "description": _MEDIA},
            "data": {"type": "string", "contentEncoding": "base64", "description": _DATA}}),
            "Model primitives")})
    deletion = _obj("foxglove.SceneEntityDeletion", "Command to remove previously published entities", {
        "timestamp": _time("time", "Timestamp of the deletion. Only matching entities earlier than this "
                                   "timestamp will be deleted."),
        "type": _enum("foxglove.SceneEntityDeletionType", "Type of deletion action to perform", [
            ("MATCHING_ID", "Delete the existing entity on the same topic that has the provided `id`"),
            ("ALL", "Delete all existing entities on the same topic")]),
        "id": {"type": "string", "description": "Identifier which must match if `type` is `MATCHING_ID`."}})
    out = _obj("foxglove.SceneUpdate", "An update to the entities displayed in a 3D scene", {
        "deletions": _arr(deletion, "Scene entities to delete"),
        "entities": _arr(entity, "Scene entities to add or replace")})
    out["$comment"] = "Generated by https://github.com/foxglove/foxglove-sdk"
    return out


_NUM_OR_NULL = {"type": ["number", "null"]}
METRICS_SCHEMA = {
    "title": "swarm.Metrics", "type": "object",
    "description": "Formation error per team at one truth tick (null where undefined)",
    "properties": {
        "tick": {"type": "integer"}, "t": {"type": "number", "description": "sim time, s"},
        "version": {"type": "integer", "description": "version of the S in force"},
        "formation_error": {"type": "array", "items": _NUM_OR_NULL, "description": "m, eq. (36)"},
        "relative_error": {"type": "array", "items": _NUM_OR_NULL,
                           "description": "formation error / desired inter-robot distance"},
        "good": {"type": "array", "items": {"type": "boolean"}, "description": "relative < 0.1"},
        "position_error": {"type": "object", "additionalProperties": _NUM_OR_NULL,
                           "description": "m, eq. (34), by robot id"},
        "alive": {"type": "integer", "description": "robots not reported lost"}},
    "required": ["tick", "t", "version", "formation_error", "relative_error", "good",
                 "position_error", "alive"]}
SCHEMAS = {SCENE: ("foxglove.SceneUpdate", _scene_update_schema()),
           METRICS: ("swarm.Metrics", METRICS_SCHEMA)}
