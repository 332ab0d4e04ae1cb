"""One way to open every ROS recording: ROS 1 bags, rosbag2 folders, bare .db3 and .mcap files.

rosbags' ``AnyReader`` reads what it can; the ``mcap`` package reads what it refuses: ros1-profile
MCAP (decoded by mcap_ros1) and MCAP files cut off before their summary (every complete chunk is
recovered, the loss is noted). Whatever the container, ``Recording.messages`` yields decoded
messages with attribute access (``msg.pose.position.x``); ``stamp_ns`` reads a header stamp of
either flavour (ROS 2 ``sec``/``nanosec``, genpy ``secs``/``nsecs``).
"""

from __future__ import annotations

import logging
import struct
from collections import Counter
from collections.abc import Callable, Collection, Iterator
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any, BinaryIO, Protocol, Self

import apsw
from mcap.exceptions import McapError
from mcap.reader import NonSeekingReader, make_reader
from mcap_ros1._vendor.genpy.message import DeserializationError
from mcap_ros1.decoder import DecoderFactory as Ros1DecoderFactory
from mcap_ros2.decoder import DecoderFactory as Ros2DecoderFactory
from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.interfaces import Nodetype
from rosbags.rosbag1 import ReaderError as Rosbag1ReaderError
from rosbags.rosbag2 import ReaderError as Rosbag2ReaderError
from rosbags.serde import SerdeError
from rosbags.typesys import Stores, TypesysError, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore
from zstandard import ZstdError

from sacrum_data.errors import ConfigError, RecordingError

__all__ = [
    "MessageTypes",
    "Recording",
    "TopicInfo",
    "find_recordings",
    "open_recording",
    "parse_message_types",
    "stamp_ns",
]

_LOG = logging.getLogger(__name__)

NS_PER_S = 1_000_000_000
RECORDING_SUFFIXES = (".bag", ".mcap", ".db3")
ROSBAG2_METADATA = "metadata.yaml"
_DECODE_ERRORS = (
    AnyReaderError,
    SerdeError,
    McapError,
    DeserializationError,
    struct.error,
    ValueError,
    IndexError,
    KeyError,
)
_CUT_ERRORS = (McapError, struct.error, EOFError, ZstdError)
_READ_ERRORS = (AnyReaderError, Rosbag1ReaderError, Rosbag2ReaderError, apsw.Error, *_CUT_ERRORS)
_ADVICE = (
    "The file may be corrupt or cut off: for a ROS 1 bag try `rosbag reindex`, for MCAP `mcap recover`, "
    "or remove it from the subject folder."
)

Decoder = Callable[[bytes], Any]
FieldTypes = dict[str, str]
Typesdict = dict[str, tuple[list[Any], list[tuple[str, Any]]]]


@dataclass(frozen=True)
class TopicInfo:
    """What one topic of a recording holds.

    Attributes:
        msgtype: The message type in ROS 2 spelling, e.g. 'geometry_msgs/msg/PoseStamped'.
        count: Messages on the topic (from the index or summary; recovered ones for a cut file).
    """

    msgtype: str
    count: int


@dataclass(frozen=True)
class MessageTypes:
    """Message definitions given by the user for recordings that store none (session.yaml's `message_types`).

    Attributes:
        definitions: Parsed field definitions by type name (``parse_message_types``).
        source: Where they were given, named in errors (the session.yaml).
    """

    definitions: Typesdict
    source: Path


def parse_message_types(texts: Collection[tuple[str, str]], source: Path) -> MessageTypes:
    """Parse ``(type name, .msg text)`` pairs; a text may reference its package's types by their short name.

    Raises:
        ConfigError: A text does not parse (naming ``source`` and the type).
    """
    definitions: Typesdict = {}
    for name, text in texts:
        try:
            definitions.update(get_types_from_msg(text, name))
        except TypesysError as err:
            reason = str(err).splitlines()[0].rstrip(":")
            raise ConfigError(
                f"The .msg text of '{name}' under 'message_types' in '{source}' does not parse "
                f"({reason}); give it as in the type's .msg file, one 'type name' field per line."
            ) from None
    return MessageTypes(definitions, source)


class _Source(Protocol):
    """A container reader behind ``Recording``."""

    topics: dict[str, TopicInfo]
    notes: list[str]
    typedefs: Typesdict

    def iter_raw(self, topics: Collection[str]) -> Iterator[tuple[str, int, bytes, Decoder]]: ...

    def add_types(self, definitions: Typesdict) -> None: ...

    def close(self) -> None: ...


class Recording:
    """An open recording: its topics, decoded messages, and notes on what was recovered or lost.

    Use as a context manager (``with open_recording(path) as recording: ...``).
    """

    def __init__(self, path: Path, source: _Source, default_store: Stores) -> None:
        self.path = path
        self.topics: dict[str, TopicInfo] = dict(sorted(source.topics.items()))
        self.notes: list[str] = source.notes
        self._source = source
        self._stock: Typestore = get_typestore(default_store)
        self.cache: dict[tuple[str, ...], Any] = {}
        """Streams already decoded from this recording (finding candidates reads what is read again)."""

    def messages(self, topics: Collection[str]) -> Iterator[tuple[str, int, Any]]:
        """Yield ``(topic, log_time_ns, message)`` for ``topics``, in log-time order (a cut MCAP: file order).

        A complete pass that yields another count than ``topics[...].count`` adds a note.

        Raises:
            RecordingError: A topic is unknown, or a message cannot be decoded (file, topic, index).
        """
        wanted = {topics} if isinstance(topics, str) else set(topics)
        if unknown := sorted(wanted - self.topics.keys()):
            raise RecordingError(
                f"Topics {unknown} not found in '{self.path}'; topics: {list(self.topics)}. "
                "Name one of these."
            )
        counts: Counter[str] = Counter()
        for topic, log_time_ns, raw, decode in self._source.iter_raw(wanted) if wanted else ():
            try:
                message = decode(raw)
            except _DECODE_ERRORS as err:
                raise RecordingError(
                    f"Cannot decode message #{counts[topic]} on '{topic}' (log time {log_time_ns} ns) in "
                    f"'{self.path}': {err}. {_ADVICE}"
                ) from err
            counts[topic] += 1
            yield topic, log_time_ns, message
        for topic in sorted(wanted):
            if counts[topic] != self.topics[topic].count:
                self._note(
                    f"'{topic}' yielded {counts[topic]} messages while the recording's index says "
                    f"{self.topics[topic].count}"
                )

    def raw_messages(self, topic: str) -> Iterator[tuple[int, bytes, Callable[[bytes], Any]]]:
        """Yield ``(log_time_ns, serialized bytes, decoder)`` of one known topic, undecoded (fast paths)."""
        if topic not in self.topics:
            raise RecordingError(f"Topic '{topic}' not found in '{self.path}'; topics: {list(self.topics)}.")
        for _, log_time_ns, raw, decode in self._source.iter_raw({topic}):
            yield log_time_ns, bytes(raw), decode

    def field_types(self, msgtype: str) -> FieldTypes:
        """Return the fields of ``msgtype`` in definition order: name -> type.

        Types are 'pkg/msg/Type' for messages, the base name ('float64', 'string') for scalars, and
        end in '[]' for arrays and sequences. Definitions embedded in the recording come first, the
        stock typestore (ROS 2 Humble or ROS 1 Noetic) fills gaps; an unknown type gives {}.
        """
        definition = self._source.typedefs.get(msgtype) or self._stock.fielddefs.get(msgtype)
        if definition is None:
            return {}
        return {name: _describe_field(desc) for name, desc in definition[1]}

    def undefined_topics(self) -> dict[str, str]:
        """Topics whose message type has no definition here (neither stored nor stock): topic -> type."""
        return {t: info.msgtype for t, info in self.topics.items() if not self.field_types(info.msgtype)}

    def _note(self, text: str) -> None:
        if text not in self.notes:
            _LOG.warning("%s: %s", self.path, text)
            self.notes.append(text)

    def close(self) -> None:
        """Release the files."""
        self._source.close()

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()


def stamp_ns(header: Any) -> int:
    """Return a header's stamp in integer ns: ROS 2 / rosbags ``sec, nanosec`` or genpy ``secs, nsecs``.

    Args:
        header: A std_msgs/Header (or a stamp itself) decoded by rosbags, mcap_ros2 or mcap_ros1.
    """
    stamp = getattr(header, "stamp", header)
    sec = getattr(stamp, "sec", None)
    if sec is None:
        return int(stamp.secs) * NS_PER_S + int(stamp.nsecs)
    return int(sec) * NS_PER_S + int(stamp.nanosec)


def find_recordings(folder: Path) -> list[Path]:
    """Return the pose recordings in a subject folder, sorted by name.

    Recordings are *.bag, *.mcap and *.db3 files, rosbag2 folders (with metadata.yaml), and the
    storage files of a folder without metadata.yaml (a rosbag2 recording that was never closed).
    Names starting with '.' or '_' are ignored.

    Raises:
        RecordingError: ``folder`` is not a folder.
    """
    if not folder.is_dir():
        raise RecordingError(f"Subject folder '{folder}' does not exist or is not a folder.")
    found: list[Path] = []
    for entry in sorted(folder.iterdir()):
        if entry.name.startswith((".", "_")):
            continue
        if entry.is_dir() and (entry / ROSBAG2_METADATA).is_file():
            found.append(entry)
        elif entry.is_dir():
            found += _storage_files(entry)
        elif entry.suffix in RECORDING_SUFFIXES:
            found.append(entry)
    return found


def open_recording(path: Path, message_types: MessageTypes | None = None) -> Recording:
    """Open a ROS 1 bag, a rosbag2 folder, or a bare .db3 / .mcap file.

    Args:
        path: The recording.
        message_types: Definitions of types the recording stores none of; those it does store win.

    Raises:
        RecordingError: The path is missing, not a recording, corrupt, unreadable or empty.
        ConfigError: ``message_types`` reference a type that is defined nowhere.
    """
    path = Path(path)
    if not path.exists():
        raise RecordingError(f"Recording '{path}' does not exist.")
    is_folder = path.is_dir()
    if not is_folder and path.suffix not in RECORDING_SUFFIXES:
        raise RecordingError(
            f"'{path}' is not a ROS recording: expected a .bag, .mcap or .db3 file or a rosbag2 folder."
        )
    if not is_folder and path.stat().st_size == 0:
        raise RecordingError(f"Recording '{path}' is empty (0 bytes); record again or remove it.")
    store = Stores.ROS1_NOETIC if path.suffix == ".bag" else Stores.ROS2_HUMBLE
    try:
        source = _open_source(path, store)
    except OSError as err:
        raise RecordingError(f"Cannot read '{path}': {err}. Check that the file is readable.") from err
    if not any(info.count for info in source.topics.values()):
        source.close()
        detail = f" ({'; '.join(source.notes)})" if source.notes else ""
        raise RecordingError(f"Recording '{path}' holds no messages{detail}; record again or remove it.")
    if message_types is not None:
        try:
            _add_message_types(source, message_types, get_typestore(store))
        except ConfigError:
            source.close()
            raise
    return Recording(path, source, store)


def _add_message_types(source: _Source, given: MessageTypes, stock: Typestore) -> None:
    """Give ``source`` the user's types it lacks, and every type they reference (the recording's or stock)."""
    known = {**stock.fielddefs, **source.typedefs}
    for name, definition in given.definitions.items():
        if name in source.typedefs and source.typedefs[name][1] != definition[1]:
            source.notes.append(
                f"'message_types' in '{given.source}' defines {name}, which the recording also defines; "
                "the recording's definition was used"
            )
    wanted = {name: d for name, d in given.definitions.items() if name not in source.typedefs}
    pending = list(wanted)
    while pending:
        name = pending.pop()
        for field_name, desc in wanted[name][1]:
            ref = _referenced_type(desc)
            if ref is None or ref in wanted or ref in source.typedefs:
                continue
            if ref not in known:
                raise ConfigError(
                    f"'message_types' in '{given.source}': field '{field_name}' of {name} is of type "
                    f"'{ref}', which neither message_types, the recording nor the stock definitions "
                    "define; add its .msg text under message_types."
                )
            wanted[ref] = known[ref]
            pending.append(ref)
    if wanted:
        source.add_types(wanted)


def _open_source(path: Path, store: Stores) -> _Source:
    """Open with rosbags; fall back to the storage files or to the mcap package where it fails."""
    files = _storage_files(path) if path.is_dir() else [path]
    has_metadata = path.is_dir() and (path / ROSBAG2_METADATA).is_file()
    if path.is_dir() and not files and not has_metadata:
        raise RecordingError(
            f"'{path}' is not a ROS recording: a rosbag2 folder needs metadata.yaml or .db3/.mcap files."
        )
    try:
        source = _open_rosbag2_folder(path, files, store) if has_metadata else _RosbagsSource(files, store)
    except AnyReaderError as err:
        source = _open_with_mcap(path, files, err)
    if path.is_dir() and not has_metadata:
        source.notes.insert(0, f"'{path}' has no {ROSBAG2_METADATA}; read its storage files directly")
    return source


def _open_with_mcap(path: Path, files: list[Path], rosbags_error: AnyReaderError) -> _Source:
    """The fallback for MCAP that rosbags refuses (ros1 profile, no summary)."""
    mcap_files = [file for file in files if file.suffix == ".mcap"]
    if not mcap_files:
        raise RecordingError(f"Cannot read '{path}': {rosbags_error}. {_ADVICE}") from rosbags_error
    _LOG.info("rosbags cannot read %s (%s); trying the mcap package", path, rosbags_error)
    try:
        return _McapSource(mcap_files)
    except _CUT_ERRORS as err:
        raise RecordingError(
            f"Cannot read '{path}': rosbags says {rosbags_error}; mcap says {err}. {_ADVICE}"
        ) from err


def _open_rosbag2_folder(path: Path, files: list[Path], store: Stores) -> _Source:
    """Open a rosbag2 folder; if topics with messages yield none, read the storage files directly."""
    source = _RosbagsSource([path], store)
    silent = source.silent_topics()
    if not silent or not files:
        return source
    source.close()
    fallback = _RosbagsSource(files, store)
    fallback.notes.append(
        f"the rosbag2 metadata of '{path}' does not match its storage (topics {silent} yielded no "
        f"messages; QoS or type strings differ?): read {[file.name for file in files]} directly"
    )
    _LOG.warning("%s: %s", path, fallback.notes[-1])
    return fallback


def _storage_files(folder: Path) -> list[Path]:
    return sorted(
        file
        for file in folder.iterdir()
        if file.suffix in (".db3", ".mcap") and not file.name.startswith((".", "_")) and file.is_file()
    )


def _describe_field(desc: Any) -> str:
    node, spec = desc
    if node == Nodetype.BASE:
        return str(spec[0])
    if node == Nodetype.NAME:
        return str(spec)
    return _describe_field(spec[0]) + "[]"


def _referenced_type(desc: Any) -> str | None:
    """The message type a field holds (also as array or sequence elements); None for scalars."""
    node, spec = desc
    if node == Nodetype.BASE:
        return None
    if node == Nodetype.NAME:
        return str(spec)
    return _referenced_type(spec[0])


def _normalise_msgtype(name: str) -> str:
    """'geometry_msgs/PoseStamped' (ROS 1) -> 'geometry_msgs/msg/PoseStamped'."""
    parts = name.split("/")
    return f"{parts[0]}/msg/{parts[1]}" if len(parts) == 2 else name


class _RosbagsSource:
    """Reads through rosbags' AnyReader; a stock-typestore fallback for definitions that do not decode."""

    def __init__(self, paths: list[Path], store: Stores) -> None:
        self._reader = AnyReader(paths, default_typestore=get_typestore(store))
        self._reader.open()
        self._stock = get_typestore(store)
        self.notes: list[str] = []
        self.typedefs: Typesdict = dict(self._reader.typestore.fielddefs)
        self.topics = {
            topic: TopicInfo(info.msgtype or info.connections[0].msgtype, info.msgcount)
            for topic, info in self._reader.topics.items()
        }
        self._decoders = {
            c.id: _FallbackDecoder(self._reader, self._stock, c.msgtype, c.topic, self.notes)
            for c in self._reader.connections
        }

    def silent_topics(self) -> list[str]:
        """Topics whose index counts messages but which yield none (a metadata/storage mismatch)."""
        silent = []
        for topic, info in self.topics.items():
            connections = [c for c in self._reader.connections if c.topic == topic]
            messages = self._reader.messages(connections=connections)
            if info.count and next(messages, None) is None:
                silent.append(topic)
            messages.close()
        return silent

    def iter_raw(self, topics: Collection[str]) -> Iterator[tuple[str, int, bytes, Decoder]]:
        connections = [c for c in self._reader.connections if c.topic in topics]
        try:
            for connection, log_time_ns, raw in self._reader.messages(connections=connections):
                yield connection.topic, log_time_ns, raw, self._decoders[connection.id]
        except _READ_ERRORS as err:
            raise RecordingError(f"Cannot read '{self._reader.paths[0]}': {err}. {_ADVICE}") from err

    def add_types(self, definitions: Typesdict) -> None:
        """Decode and describe these types too (the reader's typestore lacks them)."""
        self._reader.typestore.register(definitions)
        self.typedefs.update(definitions)

    def close(self) -> None:
        self._reader.close()


class _FallbackDecoder:
    """Decodes with the recording's own definitions; switches to the stock ones if those fail."""

    def __init__(
        self, reader: AnyReader, stock: Typestore, msgtype: str, topic: str, notes: list[str]
    ) -> None:
        self._reader, self._stock, self._msgtype, self._topic = reader, stock, msgtype, topic
        self._use_stock = False
        self._notes = notes

    def __call__(self, raw: bytes) -> Any:
        if self._use_stock:
            return self._decode_stock(raw)
        try:
            return self._reader.deserialize(raw, self._msgtype)
        except _DECODE_ERRORS:
            if self._msgtype not in self._stock.fielddefs:
                raise
            message = self._decode_stock(raw)
        self._use_stock = True
        self._notes.append(
            f"the definition of {self._msgtype} embedded for '{self._topic}' does not decode its "
            "messages; used the stock definition"
        )
        _LOG.warning(self._notes[-1])
        return message

    def _decode_stock(self, raw: bytes) -> Any:
        if self._reader.is2:
            return self._stock.deserialize_cdr(raw, self._msgtype)
        return self._stock.deserialize_ros1(raw, self._msgtype)


class _McapSource:
    """Reads MCAP with the mcap package: ros1 or ros2 encodings, with or without a summary.

    Files with a summary are read in log-time order; cut files in file order (log_time_order=True
    would hold the whole file in memory and recover nothing). Several files are read one by one.
    """

    def __init__(self, paths: list[Path]) -> None:
        self._paths = paths
        self.notes: list[str] = []
        self.typedefs: Typesdict = {}
        self.topics: dict[str, TopicInfo] = {}
        self._decoders: dict[tuple[Path, int], Decoder] = {}  # ids are per file
        self._complete: dict[Path, bool] = {}
        skipped: dict[str, str] = {}
        counts: Counter[str] = Counter()
        for path in paths:
            factories = {"ros1": Ros1DecoderFactory(), "cdr": Ros2DecoderFactory()}  # they cache by schema id
            for schema, channel, count in self._scan(path):
                factory = factories.get(channel.message_encoding)
                decoder = factory.decoder_for(channel.message_encoding, schema) if factory else None
                if decoder is None or schema is None:
                    skipped[channel.topic] = channel.message_encoding
                    continue
                self._decoders[path, channel.id] = decoder
                msgtype = _normalise_msgtype(schema.name)
                self.typedefs.update(_parse_schema(schema, msgtype))
                counts[channel.topic] += count
                self.topics.setdefault(channel.topic, TopicInfo(msgtype, 0))
        self.topics = {t: TopicInfo(info.msgtype, counts[t]) for t, info in self.topics.items()}
        if skipped:
            self.notes.append(f"skipped topics that are not ROS-encoded: {skipped}")

    def _scan(self, path: Path) -> Iterator[tuple[Any, Any, int]]:
        """Yield (schema, channel, message count) per channel, from the summary or a full scan."""
        with path.open("rb") as stream:
            reader = make_reader(stream)
            try:
                summary = reader.get_summary()
            except _CUT_ERRORS:
                summary = None
            if summary is not None and summary.statistics is not None:
                self._complete[path] = True
                message_counts = summary.statistics.channel_message_counts
                for channel_id, channel in summary.channels.items():
                    yield summary.schemas.get(channel.schema_id), channel, message_counts.get(channel_id, 0)
                return
        self._complete[path] = False
        channels: dict[int, tuple[Any, Any]] = {}
        counts: Counter[int] = Counter()
        with path.open("rb") as stream:
            recovered, error = _scan_recoverable(stream, channels, counts)
        if error is not None:
            self.notes.append(
                f"'{path}' is cut off ({type(error).__name__} at the end; no summary): recovered "
                f"{recovered} messages from its complete chunks; whatever came after them is lost"
            )
            _LOG.warning(self.notes[-1])
        for channel_id, (schema, channel) in channels.items():
            yield schema, channel, counts[channel_id]

    def iter_raw(self, topics: Collection[str]) -> Iterator[tuple[str, int, bytes, Decoder]]:
        for path in self._paths:
            with path.open("rb") as stream:
                if self._complete[path]:
                    reader = make_reader(stream)
                    try:
                        for _schema, channel, message in reader.iter_messages(topics=list(topics)):
                            if (decoder := self._decoders.get((path, channel.id))) is not None:
                                yield channel.topic, message.log_time, message.data, decoder
                    except _CUT_ERRORS as err:
                        raise RecordingError(f"Cannot read '{path}': {err}. {_ADVICE}") from err
                else:
                    yield from self._iter_cut(path, stream, topics)

    def _iter_cut(
        self, path: Path, stream: BinaryIO, topics: Collection[str]
    ) -> Iterator[tuple[str, int, bytes, Decoder]]:
        reader = NonSeekingReader(stream)
        try:
            for _schema, channel, message in reader.iter_messages(topics=list(topics), log_time_order=False):
                if (decoder := self._decoders.get((path, channel.id))) is not None:
                    yield channel.topic, message.log_time, message.data, decoder
        except _CUT_ERRORS:
            return  # the cut was noted when the file was opened

    def add_types(self, definitions: Typesdict) -> None:
        """Nothing to add: MCAP channels carry their schemas, and decoders are built from those."""

    def close(self) -> None:
        """Nothing stays open between passes."""


def _scan_recoverable(
    stream: BinaryIO, channels: dict[int, tuple[Any, Any]], counts: Counter[int]
) -> tuple[int, BaseException | None]:
    """Count messages in file order up to the first broken record; return (count, error or None)."""
    recovered = 0
    try:
        for schema, channel, _message in NonSeekingReader(stream).iter_messages(log_time_order=False):
            channels.setdefault(channel.id, (schema, channel))
            counts[channel.id] += 1
            recovered += 1
    except _CUT_ERRORS as err:
        return recovered, err
    return recovered, None


def _parse_schema(schema: Any, msgtype: str) -> Typesdict:
    """Field definitions from a ros1msg / ros2msg schema; {} if it cannot be parsed (stock types fill in)."""
    if schema.encoding not in ("ros1msg", "ros2msg"):
        return {}
    try:
        return dict(get_types_from_msg(schema.data.decode(), msgtype))
    except (TypesysError, UnicodeDecodeError) as err:
        _LOG.info("Cannot parse the schema of %s (%s); stock definitions are used", msgtype, err)
        return {}
