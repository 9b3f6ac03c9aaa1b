"""Read an albedo-cosim MCAP file back: complete files, files of runs that were killed (no summary:
their records are read in order until the data ends) and damaged files (every readable chunk is
recovered and ``LogData.damage`` says which bytes, and which log times, were lost)."""

import json
import struct
import zlib
from dataclasses import dataclass, field
from io import BytesIO

import numpy as np
from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Attachment, Channel, Chunk, DataEnd, Footer, Message, Metadata, Schema
from mcap.stream_reader import breakup_chunk

try:                                    # the same numbers as json.loads, several times faster
    from orjson import loads as _loads
except ImportError:
    _loads = json.loads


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
    damage: list = field(default_factory=list)      # where a damaged file lost what, one line each
    attachments: list = field(default_factory=list)  # mcap Attachment records (checkpoints ...)

    def instance(self, name, keys=None):
        """Signals of ``/<name>`` as numpy arrays: {'log_time_ns': ..., 'time': ..., key: ...}
        (a field that is not a number or a list of numbers stays a list of its values). With
        ``keys``, only those of its fields (those it has): the summary of a 6000-step run needs a
        few of the filter's 227 values a step, and converting them all took a second."""
        topic = self.topics.get(f"/{name}")
        if topic is None:
            raise KeyError(f"no topic /{name} in {self.path}; topics: {sorted(self.topics)}")
        out = {"log_time_ns": np.array(topic.log_times, dtype=np.int64)}
        if topic.messages:
            for key in topic.messages[0]:
                if keys is not None and key not in keys:
                    continue
                values = [m.get(key) for m in topic.messages]
                try:
                    out[key] = np.array(values, dtype=float)
                except (TypeError, ValueError):
                    out[key] = values
        return out

    def signal(self, spec):
        """(time [s], values) of ``instance.var`` or ``instance.var[i]`` (1-based)."""
        inst, dot, var = str(spec).partition(".")
        if not dot or not inst or not var:
            raise KeyError(f"{spec!r} must read INSTANCE.VARIABLE or INSTANCE.VARIABLE[i], e.g. "
                           "css.I[13] or truth.omega_BN_B")
        if inst == "tf":
            frames = sorted({m.get("child_frame_id") for m in self.topics.get("/tf", TopicData(
                "", "", {})).messages})
            raise KeyError(f"{spec}: /tf holds foxglove.FrameTransform messages of the frames "
                           f"{', '.join(map(str, frames)) or '(none)'}, not a signal; plot the "
                           "outputs they come from (the scenario's [log] tf, e.g. truth.q_BN)")
        index = None
        if var.endswith("]") and "[" in var:
            var, text = var[:-1].split("[", 1)
            try:
                index = int(text)
            except ValueError:
                raise KeyError(f"{spec}: the index {text!r} is not a whole number") from None
        data = self.instance(inst, keys=("time", var))
        if var not in data:
            messages = self.topics[f"/{inst}"].messages
            keys = list(messages[0]) if messages else []
            raise KeyError(f"/{inst} has no field {var!r}; fields: {', '.join(keys)}")
        values = data[var]
        if not isinstance(values, np.ndarray):
            raise KeyError(f"{spec}: the field {var!r} of /{inst} is not a number or a list of "
                           "numbers")
        if index is not None:
            size = values.shape[1] if values.ndim == 2 else 1
            if values.ndim != 2 or not 1 <= index <= size:
                raise KeyError(f"{spec}: {inst}.{var} has {size} component(s), numbered 1 to "
                               f"{size}")
            values = values[:, index - 1]
        return data["time"], values


_MAGIC = b"\x89MCAP0\r\n"

#: opcode -> the mcap record class read from a record's body (the others are skipped)
_RECORDS = {Opcode.SCHEMA: Schema, Opcode.CHANNEL: Channel, Opcode.MESSAGE: Message,
            Opcode.CHUNK: Chunk, Opcode.METADATA: Metadata, Opcode.DATA_END: DataEnd,
            Opcode.FOOTER: Footer, Opcode.ATTACHMENT: Attachment}


_HEADER = struct.Struct("<BQ")                  # a record's opcode and length
_MESSAGE = struct.Struct("<HIQ")                # a message's channel id, sequence, log time


class ChunkCrcError(ValueError):
    """A chunk whose uncompressed bytes do not match its CRC."""


def _chunk_records(chunk):
    """(schemas and channels, [(channel id, log time, data)]) of a chunk, its CRC checked: the
    messages read straight from the chunk's bytes (mcap's reader builds an object per field of
    each, which took as long as decoding their JSON). Compressions other than zstd and none go
    through mcap's own reader."""
    if chunk.compression == "zstd":
        import zstandard
        data = zstandard.decompress(chunk.data, chunk.uncompressed_size)
    elif chunk.compression == "":
        data = chunk.data
    else:
        records = breakup_chunk(chunk, validate_crc=True)
        return ([r for r in records if not isinstance(r, Message)],
                [(r.channel_id, r.log_time, r.data) for r in records if isinstance(r, Message)])
    if chunk.uncompressed_crc != 0 and zlib.crc32(data) != chunk.uncompressed_crc:
        raise ChunkCrcError(f"crc validation failed, expected {chunk.uncompressed_crc}, "
                            f"calculated {zlib.crc32(data)}")
    others, messages = [], []
    pos, n = 0, len(data)
    header, message = _HEADER.unpack_from, _MESSAGE.unpack_from
    while pos < n:
        op, length = header(data, pos)
        body, end = pos + 9, pos + 9 + length
        if end > n:
            raise ChunkCrcError(f"a record of {length} bytes runs past the chunk's end")
        if op == Opcode.MESSAGE:
            channel_id, _, log_time = message(data, body)
            messages.append((channel_id, log_time, data[body + 22:end]))
        elif op in (Opcode.CHANNEL, Opcode.SCHEMA):
            others.append(_RECORDS[op].read(ReadDataStream(BytesIO(data[body:end]))))
        pos = end
    return others, messages


def _plausible(data, pos):
    """True if a chunk, metadata or data-end record starts at ``pos`` (its lengths add up): where
    reading resumes after damaged bytes."""
    n = len(data)
    if pos + 9 > n or data[pos] not in (Opcode.CHUNK, Opcode.METADATA, Opcode.DATA_END):
        return False
    length = int.from_bytes(data[pos + 1:pos + 9], "little")
    body = pos + 9
    if body + length > n:
        return False
    if data[pos] == Opcode.DATA_END:
        return length == 4
    if data[pos] == Opcode.METADATA:
        name = int.from_bytes(data[body:body + 4], "little")
        if not 0 < name < 256 or body + 4 + name + 4 > body + length:
            return False
        size = int.from_bytes(data[body + 4 + name:body + 8 + name], "little")
        return 8 + name + size == length and data[body + 4:body + 4 + name].isascii()
    start, end = (int.from_bytes(data[body + k:body + k + 8], "little") for k in (0, 8))
    comp = int.from_bytes(data[body + 28:body + 32], "little")
    if start > end or comp > 4 or data[body + 32:body + 32 + comp] not in (b"", b"zstd", b"lz4"):
        return False
    records = int.from_bytes(data[body + 32 + comp:body + 40 + comp], "little")
    return 40 + comp + records == length


def _chunk_times(data, body):
    """(first, last) message log time [ns] a chunk's header names, read without the chunk."""
    return tuple(int.from_bytes(data[body + k:body + k + 8], "little") for k in (0, 8))


class _Scan:
    """Every readable record of an MCAP file, record by record: a damaged chunk (bad CRC, bad
    compression) is skipped and noted, bytes that are no record are skipped to the next record that
    reads, so that everything around the damage is recovered."""

    def __init__(self, data):
        self.data = data
        self.schemas, self.channels, self.metadata = {}, {}, {}
        self.messages = []                    # (channel id, log time, data)
        self.attachments = []                 # Attachment records, in file order
        self.damage = []                      # one line each
        self.footer = self.data_end = False
        self.tail = ""                        # a record torn off at the end (a run killed)

    def run(self):
        data, pos, n = self.data, len(_MAGIC), len(self.data)
        while pos < n and not self.footer:
            if pos + 9 > n:
                self.tail = f"the file ends inside a record at byte {pos} of {n}"
                break
            op, length = data[pos], int.from_bytes(data[pos + 1:pos + 9], "little")
            end = pos + 9 + length
            if op not in Opcode._value2member_map_ or end > n:
                pos = self._skip(pos)
                continue
            self._record(op, pos, end)
            pos = end

    def _skip(self, pos):
        """Skip from ``pos`` to the next record that reads; note the bytes lost."""
        nxt = next((p for p in range(pos + 1, len(self.data)) if _plausible(self.data, p)), None)
        stop = len(self.data) if nxt is None else nxt
        torn = self.data[pos] in Opcode._value2member_map_ and pos + 9 + int.from_bytes(
            self.data[pos + 1:pos + 9], "little") > len(self.data)
        if nxt is None and torn:
            self.tail = f"the file ends inside a record at byte {pos} of {len(self.data)}"
        elif not (self.data_end and nxt is None):     # an unreadable summary loses no message
            self.damage.append(f"bytes {pos}..{stop}: not readable as MCAP records (skipped)")
        return stop

    def _record(self, op, pos, end):
        cls = _RECORDS.get(op)
        if cls is None:
            return
        stream = ReadDataStream(BytesIO(self.data[pos + 9:end]))
        try:
            record = cls.read(stream, end - pos - 9) if cls is Message else cls.read(stream)
            inner, messages = _chunk_records(record) if cls is Chunk else ([record], ())
        except Exception as exc:                  # a damaged record: its bytes are lost
            what = type(exc).__name__
            if op == Opcode.CHUNK:
                t0, t1 = _chunk_times(self.data, pos + 9)
                self.damage.append(f"bytes {pos}..{end}: a chunk of messages logged "
                                   f"{_utc(t0)} .. {_utc(t1)} is damaged ({what}: {exc})")
            else:
                self.damage.append(f"bytes {pos}..{end}: a {Opcode(op).name.lower()} record is "
                                   f"damaged ({what}: {exc})")
            return
        self.messages.extend(messages)
        for r in inner:
            if isinstance(r, Schema):
                self.schemas[r.id] = r
            elif isinstance(r, Channel):
                self.channels[r.id] = r
            elif isinstance(r, Message):
                self.messages.append((r.channel_id, r.log_time, r.data))
            elif isinstance(r, Metadata):
                self.metadata[r.name] = dict(r.metadata)
            elif isinstance(r, Attachment):
                self.attachments.append(r)
            elif isinstance(r, DataEnd):
                self.data_end = True
            elif isinstance(r, Footer):
                self.footer = self.data.endswith(_MAGIC)


def _utc(ns):
    from datetime import datetime, timezone
    return datetime.fromtimestamp(ns // 10**9, timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")


def scan_log(path):
    """Every readable record of the MCAP file ``path``, undecoded: an object with ``schemas`` and
    ``channels`` ({id: record}), ``messages`` [(channel id, log time [ns], bytes)] in file order,
    ``metadata`` {name: {key: value}}, ``attachments`` [Attachment], ``damage`` (one line per part
    lost), ``footer`` and ``data_end`` (a complete file); None if the file is no MCAP file.
    ValueError for a folder or a missing file."""
    try:
        with open(path, "rb") as f:
            data = f.read()
    except IsADirectoryError:
        raise ValueError(f"{path} is a folder, not an MCAP log") from None
    except FileNotFoundError:
        raise ValueError(f"{path}: no such file") from None
    if not data.startswith(_MAGIC):
        return None
    scan = _Scan(data)
    scan.run()
    return scan


def raw_topics(path):
    """{topic: [(log time [ns], message bytes)]} of the MCAP file ``path``, undecoded, as written
    (for comparing logs bit for bit); {} for a file that is no MCAP file."""
    scan = scan_log(path)
    out = {}
    for channel_id, log_time, payload in (scan.messages if scan is not None else ()):
        channel = scan.channels.get(channel_id)
        if channel is not None:
            out.setdefault(channel.topic, []).append((log_time, payload))
    return out


#: topics that hold wall-clock times: different in every run of the same scenario and seed
WALL_CLOCK_TOPICS = frozenset({"/timing"})
#: topics with one message a step from step 1 on (none at t = 0); every other topic starts at 0
FROM_STEP_ONE_TOPICS = frozenset({"/timing"})


def run_topics(path):
    """:func:`raw_topics` of ``path`` without :data:`WALL_CLOCK_TOPICS`: what two runs of the same
    scenario and seed (or a run and its resumed copy) must have bit for bit."""
    return {t: m for t, m in raw_topics(path).items() if t not in WALL_CLOCK_TOPICS}


def _time_order(topics):
    """Each TopicData's messages in log-time order (a stable sort: a chunk's own order is kept)."""
    for topic in topics.values():
        order = sorted(range(len(topic.log_times)), key=topic.log_times.__getitem__)
        if order != list(range(len(order))):
            topic.log_times = [topic.log_times[i] for i in order]
            topic.messages = [topic.messages[i] for i in order]


def kept_log(path, kept, metadata):
    """The LogData that :func:`read_log` ``(path, keep)`` returns for the complete log ``path``,
    made from the message bytes its writer kept (``McapLog.kept()``: {topic: (schema name,
    schema, [(log time, bytes)])}) and the metadata it wrote, without reading the file: the same
    bytes decoded by the same decoder (tests/test_scene_speed.py compares the two)."""
    topics = {}
    for name, (schema_name, schema, messages) in kept.items():
        topic = topics[name] = TopicData(name, schema_name, json.loads(json.dumps(schema)))
        topic.log_times = [t for t, _ in messages]
        topic.messages = [_loads(data) for _, data in messages]
    _time_order(topics)
    return LogData(str(path), True, topics, {k: dict(v) for k, v in metadata.items()})


def read_log(path, keep=None):
    """Read every message and metadata record of ``path`` (see :class:`LogData`): a complete log,
    the log of a run that was killed (no summary: read until the data ends), or a damaged file,
    from which every readable chunk is recovered and ``damage`` says where the rest was.
    ``keep(topic, schema name)``, if given, says which topics to decode; the others are left
    out of ``LogData.topics``."""
    scan = scan_log(path)
    if scan is None:
        return LogData(str(path), False, {}, {}, "no MCAP magic at the start: not an MCAP file")
    topics, lost, skipped = {}, 0, set()
    for channel_id, log_time, payload in scan.messages:
        channel = scan.channels.get(channel_id)
        if channel is None:
            lost += 1
            continue
        if channel_id in skipped:
            continue
        topic = topics.get(channel.topic)
        if topic is None:
            schema = scan.schemas.get(channel.schema_id)
            if keep is not None and not keep(channel.topic, schema.name if schema else ""):
                skipped.add(channel_id)
                continue
            topic = topics[channel.topic] = TopicData(
                channel.topic, schema.name if schema else "",
                json.loads(schema.data) if schema and schema.data else {})
        topic.log_times.append(log_time)
        topic.messages.append(_loads(payload))
    if lost:
        scan.damage.append(f"{lost} messages of channels whose definition was in a damaged part")
    _time_order(topics)
    complete = scan.footer and scan.data_end
    problem = "; ".join(scan.damage[:3]) + (f"; and {len(scan.damage) - 3} more"
                                            if len(scan.damage) > 3 else "")
    if not complete and not problem:
        problem = f"no summary: the run did not finish ({scan.tail or 'no end record'})"
    return LogData(str(path), complete, topics, scan.metadata, problem, scan.damage,
                   scan.attachments)
