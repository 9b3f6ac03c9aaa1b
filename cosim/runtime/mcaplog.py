"""MCAP logging of a co-simulation: one JSON topic per instance, /tf for Foxglove, metadata.

- ``/<instance>``: JSON messages, schema encoding ``jsonschema``; each message holds the
  instance's outputs at one communication point, a vector ``x[1..n]`` as the key ``x`` with a list,
  plus ``time`` (simulation time [s]). The schema is made from the FMU's model description: one
  property per output, its description starting with the unit in brackets.
- ``/tf``: ``foxglove.FrameTransform`` messages (JSON) for the frames named in the scenario's
  ``[log] tf`` (``B`` the truth body frame, ``B_est`` the estimate), each relative to ``N``.
- Log and publish times are UTC nanoseconds since the Unix epoch: epoch + k h, from the step index.
- A metadata record ``albedo-cosim`` holds the scenario text, the package versions, the seeds and
  what the master decided (execution order, delayed connections, map fall-backs).

Chunks are small (64 KiB by default) and written straight to an unbuffered file, so a run that is
killed keeps everything but its last chunk; :meth:`McapLog.finish` writes the summary.
"""

import json
import math
import os

from mcap.writer import CompressionType, Writer

from .validate import unit_of

try:                                    # optional: turns floats into text about ten times faster
    import orjson

    def _dumps(obj):
        return orjson.dumps(obj)
except ImportError:                     # the standard library gives the same numbers, slower
    def _dumps(obj):
        return json.dumps(obj, separators=(",", ":")).encode()

FRAME_TRANSFORM_SCHEMA = {
    "title": "foxglove.FrameTransform",
    "description": "A transform between two reference frames in 3D space",
    "type": "object",
    "properties": {
        "timestamp": {"type": "object", "title": "time",
                      "properties": {"sec": {"type": "integer", "minimum": 0},
                                     "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999}}},
        "parent_frame_id": {"type": "string", "description": "Name of the parent frame"},
        "child_frame_id": {"type": "string", "description": "Name of the child frame"},
        "translation": {"type": "object", "title": "foxglove.Vector3",
                        "properties": {k: {"type": "number"} for k in "xyz"}},
        "rotation": {"type": "object", "title": "foxglove.Quaternion",
                     "properties": {k: {"type": "number"} for k in "xyzw"}},
    },
}


def output_groups(model_description):
    """[(key, [variables])]: the FMU's outputs grouped by vector base name, in file order."""
    groups, order = {}, []
    for v in model_description.modelVariables:
        if v.causality != "output":
            continue
        base = v.name.split("[", 1)[0] if v.name.endswith("]") else v.name
        if base not in groups:
            groups[base] = []
            order.append(base)
        groups[base].append(v)
    return [(key, groups[key]) for key in order]


def instance_schema(model_description, groups):
    """JSON Schema of an instance's messages."""
    props = {"time": {"type": "number", "description": "[s] simulation time"}}
    for key, variables in groups:
        first = variables[0]
        text = first.description or ""
        if len(variables) == 1 and not first.name.endswith("]"):
            props[key] = {"type": "number", "description": text}
        else:
            # the element's label off: ', x' or ', element 3' (FMI 2), ', element [2,3]' (FMI 3)
            base = text[:text.rindex(", element ")] if ", element " in text else \
                text.rsplit(",", 1)[0] if "," in text else text
            props[key] = {"type": "array", "items": {"type": "number"},
                          "minItems": len(variables), "maxItems": len(variables),
                          "description": base or f"[{unit_of(first)}] {key}"}
    return {"title": f"albedo_cosim.{model_description.modelName}", "type": "object",
            "properties": props, "required": list(props)}


def quaternion_of(values):
    """(x, y, z, w) from a quaternion (4 values) or an MRP (3 values)."""
    if len(values) == 4:
        n = math.sqrt(sum(v * v for v in values)) or 1.0
        return [v / n for v in values]
    s1, s2, s3 = values
    ss = s1 * s1 + s2 * s2 + s3 * s3
    return [2 * s1 / (1 + ss), 2 * s2 / (1 + ss), 2 * s3 / (1 + ss), (1 - ss) / (1 + ss)]


class _WriteThrough:
    """A file the mcap Writer writes to, passing every write straight to the OS (no buffer that a
    killed process could lose). The Writer wraps raw files in a buffer of its own, so it is given
    this object instead."""

    def __init__(self, path):
        # a path (created; an existing file is refused) or an open descriptor, which is then owned
        self._fd = path if isinstance(path, int) else os.open(
            path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
        self._pos = 0

    def write(self, data):
        view = memoryview(data).cast("B")
        while view:
            n = os.write(self._fd, view)
            view = view[n:]
            self._pos += n
        return len(data)

    def tell(self):
        return self._pos

    def flush(self):
        pass

    def close(self):
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None


class McapLog:
    """Writer of one run's MCAP file. Use as a context manager or call :meth:`finish`.

    ``path``: a file to create (an existing one is refused), or an open, empty, writable file
    descriptor, which the log then owns and closes (the master hands it a duplicate of its
    :class:`~cosim.runtime.outputs.OutputFile`'s descriptor).
    """

    def __init__(self, path, chunk_size=64 * 1024, compression=CompressionType.ZSTD):
        self.path = path
        # each chunk goes to the OS as soon as the writer emits it
        self._file = _WriteThrough(path)
        self.writer = Writer(self._file, chunk_size=chunk_size, compression=compression)
        self.writer.start(profile="", library="albedo-cosim")
        self.channels = {}
        self.messages = 0
        self._tf_channel = None
        self._finished = False

    def add_instance(self, name, model_description):
        groups = output_groups(model_description)
        schema = instance_schema(model_description, groups)
        schema_id = self.writer.register_schema(name=schema["title"], encoding="jsonschema",
                                                data=json.dumps(schema).encode())
        channel = self.writer.register_channel(topic=f"/{name}", message_encoding="json",
                                               schema_id=schema_id)
        self.channels[name] = (channel, groups)
        return groups

    def add_tf(self):
        schema_id = self.writer.register_schema(name="foxglove.FrameTransform",
                                                encoding="jsonschema",
                                                data=json.dumps(FRAME_TRANSFORM_SCHEMA).encode())
        self._tf_channel = self.writer.register_channel(topic="/tf", message_encoding="json",
                                                        schema_id=schema_id)

    def write(self, name, log_time_ns, payload):
        """One message on ``/<name>``; ``payload`` is a dict (JSON-serialisable)."""
        channel = self.channels[name][0]
        self.writer.add_message(channel, log_time=log_time_ns, publish_time=log_time_ns,
                                data=_dumps(payload))
        self.messages += 1

    def write_tf(self, log_time_ns, child, rotation_xyzw, parent="N"):
        sec, nsec = divmod(log_time_ns, 1_000_000_000)
        x, y, z, w = rotation_xyzw
        message = {"timestamp": {"sec": sec, "nsec": nsec}, "parent_frame_id": parent,
                   "child_frame_id": child, "translation": {"x": 0.0, "y": 0.0, "z": 0.0},
                   "rotation": {"x": x, "y": y, "z": z, "w": w}}
        self.writer.add_message(self._tf_channel, log_time=log_time_ns, publish_time=log_time_ns,
                                data=_dumps(message))
        self.messages += 1

    def metadata(self, name, values):
        self.writer.add_metadata(name, {k: v if isinstance(v, str) else json.dumps(v)
                                        for k, v in values.items()})

    def finish(self):
        """Write the summary and close the file (idempotent)."""
        if self._finished:
            return
        self._finished = True
        try:
            self.writer.finish()
        finally:
            self._file.close()

    def abandon(self):
        """Close the file without a summary (its chunks so far stay readable)."""
        if not self._finished:
            self._finished = True
            self._file.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.finish()
        return False


__all__ = ["McapLog", "output_groups", "instance_schema", "quaternion_of"]
