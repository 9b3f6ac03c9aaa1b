"""Read an albedo-cosim MCAP file back: complete files through their summary, and files of runs
that were killed (no summary) by reading their records in order until the data ends."""

import json
from dataclasses import dataclass, field

import numpy as np
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, Message, Metadata, Schema
from mcap.stream_reader import StreamReader


@dataclass
class TopicData:
    topic: str
    schema_name: str
    schema: dict
    log_times: list = field(default_factory=list)     # [ns]
    messages: list = field(default_factory=list)      # decoded JSON dicts


@dataclass
class LogData:
    path: str
    complete: bool                      # the file has its summary (the run finished)
    topics: dict                        # topic -> TopicData
    metadata: dict                      # name -> {key: value}
    problem: str = ""                   # why reading stopped early, for an incomplete file

    def instance(self, name):
        """Signals of ``/<name>`` as numpy arrays: {'log_time_ns': ..., 'time': ..., key: ...}."""
        topic = self.topics.get(f"/{name}")
        if topic is None:
            raise KeyError(f"no topic /{name} in {self.path}; topics: {sorted(self.topics)}")
        out = {"log_time_ns": np.array(topic.log_times, dtype=np.int64)}
        if topic.messages:
            for key in topic.messages[0]:
                out[key] = np.array([m[key] for m in topic.messages], dtype=float)
        return out

    def signal(self, spec):
        """(time [s], values) of ``instance.var`` or ``instance.var[i]`` (1-based)."""
        inst, var = spec.split(".", 1)
        data = self.instance(inst)
        index = None
        if var.endswith("]") and "[" in var:
            var, text = var[:-1].split("[", 1)
            try:
                index = int(text)
            except ValueError:
                raise KeyError(f"{spec}: the index {text!r} is not a whole number") from None
        if var not in data:
            keys = [k for k in data if k != "log_time_ns"]
            raise KeyError(f"/{inst} has no field {var!r}; fields: {', '.join(keys)}")
        values = data[var]
        if index is not None:
            size = values.shape[1] if values.ndim == 2 else 1
            if values.ndim != 2 or not 1 <= index <= size:
                raise KeyError(f"{spec}: {inst}.{var} has {size} component(s), numbered 1 to "
                               f"{size}")
            values = values[:, index - 1]
        return data["time"], values


def _decode(message, channels, schemas, topics):
    channel = channels[message.channel_id]
    topic = topics.get(channel.topic)
    if topic is None:
        schema = schemas.get(channel.schema_id)
        topic = topics[channel.topic] = TopicData(
            channel.topic, schema.name if schema else "",
            json.loads(schema.data) if schema and schema.data else {})
    topic.log_times.append(message.log_time)
    topic.messages.append(json.loads(message.data))


def read_log(path):
    """Read every message and metadata record of ``path`` (see :class:`LogData`)."""
    topics, metadata = {}, {}
    with open(path, "rb") as f:
        try:
            reader = make_reader(f)
            summary = reader.get_summary()
        except (McapError, ValueError, EOFError, OSError):
            summary = None
        if summary is not None:
            for schema, channel, message in reader.iter_messages(log_time_order=True):
                _decode(message, {channel.id: channel}, {schema.id: schema} if schema else {}, topics)
            for record in reader.iter_metadata():
                metadata[record.name] = dict(record.metadata)
            return LogData(str(path), True, topics, metadata)
    # no summary: a run that did not finish; read the records as they come
    channels, schemas, problem = {}, {}, ""
    with open(path, "rb") as f:
        try:
            for record in StreamReader(f, skip_magic=False, emit_chunks=False).records:
                if isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Channel):
                    channels[record.id] = record
                elif isinstance(record, Message):
                    _decode(record, channels, schemas, topics)
                elif isinstance(record, Metadata):
                    metadata[record.name] = dict(record.metadata)
                elif isinstance(record, Chunk):
                    pass
        except Exception as exc:                 # the torn last record of a killed run
            problem = f"{type(exc).__name__}: {exc}"
    return LogData(str(path), False, topics, metadata, problem)
