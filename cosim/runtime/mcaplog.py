"""MCAP logging of a co-simulation: one JSON topic per instance, /tf for Foxglove, metadata.

- ``/<instance>``: JSON messages, schema encoding ``jsonschema``; each message holds the
  instance's outputs at one communication point, a vector ``x[1..n]`` as the key ``x`` with a list,
  plus ``time`` (simulation time [s]). The schema is made from the FMU's model description: one
  property per output, its description starting with the unit in brackets.
- ``/tf``: ``foxglove.FrameTransform`` messages (JSON) for the frames named in the scenario's
  ``[log] tf`` (``B`` the truth body frame, ``B_est`` the estimate), each relative to ``N``.
- ``/timing``: one JSON message a step (log time: the end of the step), each instance's fmi2DoStep
  (fmi3DoStep) wall time [s] under its instance name and ``master`` [s] for the rest of the step
  (setting inputs, reading outputs, the log record, this message of the step before), so that
  the values of a message add up to the step's wall time. ``albedo-cosim inspect --timing LOG``
  summarises it.
- Log and publish times are UTC nanoseconds since the Unix epoch: epoch + k h, from the step index.
- A metadata record ``albedo-cosim`` holds the scenario text, the package versions, the seeds and
  what the master decided (execution order, delayed connections, map fall-backs).

- ``/scene`` and ``/<filter>/attitude_error``: the review scene (:mod:`cosim.runtime.scene`).
- Attachments ``albedo-cosim-checkpoint``: the run's checkpoints (:mod:`cosim.runtime.checkpoint`).

Chunks are small (64 KiB by default) and written straight to an unbuffered file, so a run that is
killed keeps everything but its last chunk; :meth:`McapLog.flush` finishes a chunk early (before a
checkpoint); :meth:`McapLog.finish` writes the summary.
"""

import json
import math
import os
import struct

from mcap.opcode import Opcode
from mcap.records import MessageIndex
from mcap.writer import CompressionType, Writer

from .validate import unit_of

try:                                    # optional: turns floats into text about ten times faster
    import orjson

    def _dumps(obj):
        return orjson.dumps(obj)

    def frozen(obj):
        """``obj`` encoded once, to be placed in the messages of many steps: its text goes into
        each message as it is (orjson.Fragment), the same text ``obj`` itself would give."""
        return orjson.Fragment(orjson.dumps(obj))
except ImportError:                     # the standard library gives the same numbers, slower
    def _dumps(obj):
        return json.dumps(obj, separators=(",", ":")).encode()

    def frozen(obj):
        return obj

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


_MESSAGE_HEAD = struct.Struct("<BQHIQQ")   # opcode, length, channel, sequence, log and publish time


class _LeanWriter(Writer):
    """mcap's Writer with a leaner :meth:`add_message`: the message record packed in one struct
    call into the open chunk, and the chunk's message index and the file's statistics kept as
    the Writer keeps them (the file is byte for byte the Writer's: tests/test_fast_paths.py).
    The Writer builds an object per message and writes each field apart, which took 13-25 us a
    message, most of the log's cost a step. Needs mcap's Writer internals as of mcap 1.x; where
    they differ, the Writer's own method is used."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._lean = all(hasattr(self, name) for name in (
            "_Writer__statistics", "_Writer__chunk_builder", "_Writer__maybe_finalize_chunk")) \
            and self._Writer__chunk_builder is not None \
            and hasattr(self._Writer__chunk_builder, "record_writer")

    def add_message(self, channel_id, log_time, data, publish_time, sequence=0):
        if not self._lean:
            return super().add_message(channel_id, log_time, data, publish_time, sequence)
        stats = self._Writer__statistics
        if stats.message_count == 0 or log_time < stats.message_start_time:
            stats.message_start_time = log_time
        if log_time > stats.message_end_time:
            stats.message_end_time = log_time
        stats.channel_message_counts[channel_id] += 1
        stats.message_count += 1
        chunk = self._Writer__chunk_builder
        if chunk.num_messages == 0 or log_time < chunk.message_start_time:
            chunk.message_start_time = log_time
        if log_time > chunk.message_end_time:
            chunk.message_end_time = log_time
        index = chunk.message_indices.get(channel_id)
        if index is None:
            index = chunk.message_indices[channel_id] = MessageIndex(channel_id=channel_id,
                                                                     records=[])
        buffer = chunk.record_writer._buffer
        index.records.append((log_time, buffer.tell()))
        chunk.num_messages += 1
        buffer.write(_MESSAGE_HEAD.pack(Opcode.MESSAGE, 22 + len(data), channel_id, sequence,
                                        log_time, publish_time))
        buffer.write(data)
        self._Writer__maybe_finalize_chunk()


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


class _NoFile:
    """The part of mcap's Writer a log without a file needs: channel and schema ids, nothing
    written."""

    def __init__(self):
        self._ids = 0

    def _next(self, **_):
        self._ids += 1
        return self._ids

    register_schema = register_channel = _next

    def _nothing(self, *args, **kwargs):
        return None

    start = finish = flush = add_message = add_metadata = add_attachment = _nothing


class McapLog:
    """Writer of one run's MCAP file. Use as a context manager or call :meth:`finish`.

    ``path``: a file to create (an existing one is refused), or an open, empty, writable file
    descriptor, which the log then owns and closes (the master hands it a duplicate of its
    :class:`~cosim.runtime.outputs.OutputFile`'s descriptor); or None: no file, only the
    messages of the topics of :meth:`keep` kept in memory (a campaign's run, read for its
    metrics only: :attr:`memory`).
    """

    def __init__(self, path, chunk_size=64 * 1024, compression=CompressionType.ZSTD):
        self.path = path
        self.memory = path is None
        if self.memory:
            self._file, self.writer = None, _NoFile()
        else:
            # each chunk goes to the OS as soon as the writer emits it
            self._file = _WriteThrough(path)
            self.writer = _LeanWriter(self._file, chunk_size=chunk_size, compression=compression)
        self.writer.start(profile="", library="albedo-cosim")
        self.channels = {}
        self.topics = {}                # topic -> channel id, for the topics of add_channel
        self.messages = 0
        self._tf_channel = self._timing_channel = None
        self._finished = False
        self._described = {}            # instance channel id -> (topic, schema name, schema)
        self._kept = {}                 # channel id -> [(log time, bytes)] of the kept topics
        self.written_metadata = {}      # name -> {key: text}, as a reader gets it back

    def add_instance(self, name, model_description):
        groups = output_groups(model_description)
        schema = instance_schema(model_description, groups)
        schema_id = self.writer.register_schema(name=schema["title"], encoding="jsonschema",
                                                data=json.dumps(schema).encode())
        channel = self.writer.register_channel(topic=f"/{name}", message_encoding="json",
                                               schema_id=schema_id)
        self.channels[name] = (channel, groups)
        self._described[channel] = (f"/{name}", schema["title"], schema)
        return groups

    def keep(self, wanted):
        """Keep the bytes of every message written from now on (:meth:`write`, :meth:`write_raw`)
        on the instance topics registered so far for which ``wanted(topic, schema name)`` is
        true, for :meth:`kept`: the end-of-run summary and a campaign's metrics read them instead
        of reading the file back (which decompresses every chunk, the review scene's included:
        1.6-2.7 s after a 6000-s run)."""
        for channel, (topic, schema_name, _) in self._described.items():
            if wanted(topic, schema_name):
                self._kept.setdefault(channel, [])

    def keeps(self, topic):
        """True if the messages of ``topic`` are kept (:meth:`keep`)."""
        return any(self._described[c][0] == topic for c in self._kept)

    def kept(self):
        """{topic: (schema name, schema, [(log time [ns], message bytes)])} of :meth:`keep`."""
        return {self._described[c][0]: (*self._described[c][1:], messages)
                for c, messages in self._kept.items()}

    def add_tf(self):
        schema_id = self.writer.register_schema(name="foxglove.FrameTransform",
                                                encoding="jsonschema",
                                                data=json.dumps(FRAME_TRANSFORM_SCHEMA).encode())
        self._tf_channel = self.writer.register_channel(topic="/tf", message_encoding="json",
                                                        schema_id=schema_id)

    def add_timing(self, names):
        """The ``/timing`` topic for the instances ``names`` (in execution order)."""
        props = {"time": {"type": "number", "description": "[s] simulation time at the end of the step"}}
        for name in names:
            props[name] = {"type": "number", "description": f"[s] wall time of {name}'s doStep"}
        props["master"] = {"type": "number", "description": "[s] wall time of the rest of the step"}
        schema = {"title": "albedo_cosim.StepTiming", "type": "object", "properties": props,
                  "required": list(props)}
        schema_id = self.writer.register_schema(name=schema["title"], encoding="jsonschema",
                                                data=json.dumps(schema).encode())
        self._timing_channel = self.writer.register_channel(topic="/timing", message_encoding="json",
                                                            schema_id=schema_id)
        keys = ["time", *names, "master"]
        add, dumps, channel = self.writer.add_message, _dumps, self._timing_channel

        def write_timing(log_time_ns, t, seconds, master):
            """One /timing message: ``seconds`` the instances' doStep times, in ``names`` order."""
            add(channel, log_time=log_time_ns, publish_time=log_time_ns,
                data=dumps(dict(zip(keys, (t, *seconds, master)))))
            self.messages += 1
        return write_timing

    def add_channel(self, topic, schema_name, schema):
        """A JSON topic of its own (not an instance's): ``schema`` is its JSON Schema."""
        schema_id = self.writer.register_schema(name=schema_name, encoding="jsonschema",
                                                data=json.dumps(schema).encode())
        self.topics[topic] = self.writer.register_channel(topic=topic, message_encoding="json",
                                                          schema_id=schema_id)

    def write_topic(self, topic, log_time_ns, payload):
        """One message on a topic of :meth:`add_channel`."""
        self.writer.add_message(self.topics[topic], log_time=log_time_ns,
                                publish_time=log_time_ns, data=_dumps(payload))
        self.messages += 1

    def channel_ids(self):
        """{topic: channel id} of every topic registered so far."""
        out = {f"/{name}": channel for name, (channel, _) in self.channels.items()}
        if self._tf_channel is not None:
            out["/tf"] = self._tf_channel
        if self._timing_channel is not None:
            out["/timing"] = self._timing_channel
        out.update(self.topics)
        return out

    def write_raw(self, channel_id, log_time_ns, data):
        """One message whose bytes are given (copied from another log, unchanged)."""
        self.writer.add_message(channel_id, log_time=log_time_ns, publish_time=log_time_ns,
                                data=data)
        self.messages += 1
        kept = self._kept.get(channel_id)
        if kept is not None:
            kept.append((log_time_ns, data))

    def flush(self):
        """Finish the chunk in progress and pass it to the OS: a process killed after this keeps
        every message written so far (Writer.flush, in mcap 1.6)."""
        self.writer.flush()

    def attach(self, name, log_time_ns, media_type, data):
        """An MCAP attachment record (outside the chunks), written to the OS at once."""
        self.writer.add_attachment(create_time=log_time_ns, log_time=log_time_ns, name=name,
                                   media_type=media_type, data=data)

    def write(self, name, log_time_ns, payload):
        """One message on ``/<name>``; ``payload`` is a dict (JSON-serialisable)."""
        channel = self.channels[name][0]
        kept = self._kept.get(channel)
        if kept is None and self.memory:
            return                      # no file, and not kept: nothing to encode
        data = _dumps(payload)
        self.writer.add_message(channel, log_time=log_time_ns, publish_time=log_time_ns,
                                data=data)
        self.messages += 1
        if kept is not None:
            kept.append((log_time_ns, data))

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
        texts = {k: v if isinstance(v, str) else json.dumps(v) for k, v in values.items()}
        self.writer.add_metadata(name, texts)
        self.written_metadata[name] = texts

    def finish(self):
        """Write the summary and close the file (idempotent)."""
        if self._finished:
            return
        self._finished = True
        try:
            self.writer.finish()
        finally:
            if self._file is not None:
                self._file.close()

    def abandon(self):
        """Close the file without a summary (its chunks so far stay readable)."""
        if not self._finished:
            self._finished = True
            if self._file is not None:
                self._file.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.finish()
        return False


__all__ = ["McapLog", "frozen", "output_groups", "instance_schema", "quaternion_of"]
