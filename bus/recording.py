"""Record the stack's traffic to an MCAP file that standard tools decode, read it back as the exact
binary messages, and replay it on the bus.

File layout
-----------
A standard MCAP file (profile ``pdmp``) whose every schema has encoding ``jsonschema`` and every
channel message encoding ``json`` (:mod:`bus.mcap_schemas`), so Foxglove, the ``mcap`` tooling and
any JSON decoder read every field without this project's code:

========================================  ==========================  =========================
topic                                     schema                      from
========================================  ==========================  =========================
the Zenoh key, e.g. ``pdmp/robot/r1/state``  ``pdmp.<Type>`` (one per    every valid message
                                          ``bus.schema`` type)
the Zenoh key                             ``pdmp.RawPayload``         payloads that are not a
                                                                      valid message (base64)
``foxglove/tf``                           ``foxglove.FrameTransform``  ``RobotState``
``foxglove/robot/<id>/pose``              ``foxglove.PoseInFrame``     ``RobotState``
``foxglove/scene/obstacles``              ``foxglove.SceneUpdate``     ``Obstacles``
``foxglove/robot/<id>/plan``              ``foxglove.SceneUpdate``     ``Trajectory``
========================================  ==========================  =========================

Each channel's metadata says what it is: ``pdmp_role`` = ``message`` (with ``zenoh_key``,
``pdmp_type_version``), ``raw`` (with ``zenoh_key``) or ``foxglove`` (derived; never replayed).
``log_time`` = ``publish_time`` = receive time [ns since the Unix epoch]; sequence numbers count
per key. The wire format on Zenoh stays the binary one of :mod:`bus.schema`:
:func:`read_recording` re-encodes each JSON message into exactly the payload that was received
(the writer checks that each payload is the encoder's own rendering of its message before it
stores JSON, and stores the bytes as ``pdmp.RawPayload`` when it is not).

Crash safety
------------
A live recording (:class:`Recorder`, the default of :class:`RecordingWriter`) is written
unchunked and uncompressed, and the file is flushed after every batch of messages, so a recorder
killed with SIGKILL leaves a file that is valid up to the last flushed message; only the summary
and footer are missing. :func:`read_recording` reads such a file sequentially, without the
summary, and stops cleanly at the cut (a record cut in half is discarded). A recorder closed
normally writes the summary and footer. Offline copies (``convert``) are written in zstd-compressed
chunks instead (``compact``), which every MCAP reader also reads.

Recordings of the former format (every channel ``pdmp-bin/1`` with a documentation schema) are
refused by :func:`read_recording` with a message naming the ``convert`` command.

Command line::

    python -m bus.recording record run.mcap [--key-expr 'pdmp/**']
    python -m bus.recording play run.mcap [--speed 2 | --fast] [--only 'pdmp/robot/*/state' ...]
    python -m bus.recording convert OLD.mcap NEW.mcap [--crash-safe] [--no-foxglove]
"""

from __future__ import annotations

import argparse
import errno
import json
import logging
import os
import queue
import signal
import threading
import time
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path
from typing import IO, Any, Final

import zenoh
from mcap.exceptions import EndOfFile, McapError
from mcap.reader import NonSeekingReader
from mcap.writer import CompressionType, IndexType, Writer

from bus import keys, mcap_schemas, schema
from bus.node import Bus
from bus.session import session_config
from bus.validation import positive_number_or_none

logger = logging.getLogger(__name__)

PROFILE: Final = "pdmp"
LIBRARY: Final = "pdmp-stack bus.recording"
FORMAT_VERSION: Final = "1"
"""Version of this file layout (channel metadata ``pdmp_format_version``)."""
SCHEMA_ENCODING: Final = mcap_schemas.SCHEMA_ENCODING
MESSAGE_ENCODING: Final = mcap_schemas.MESSAGE_ENCODING
LEGACY_MESSAGE_ENCODING: Final = schema.MESSAGE_ENCODING
"""Message encoding of the former recordings (raw binary payloads)."""
ROLE_MESSAGE: Final = "message"
ROLE_RAW: Final = "raw"
ROLE_FOXGLOVE: Final = "foxglove"


class RecordingWriter:
    """Append samples to an MCAP file as JSON (see the module docstring; thread-safe).

    Parameters
    ----------
    path : str or Path
        File to create (overwritten).
    compact : bool
        False (default): unchunked, uncompressed and flushed after every write, so that a cut
        file stays readable. True: zstd-compressed chunks, for offline copies.
    foxglove : bool
        Also write the Foxglove topics derived from poses, obstacles and plans.
    """

    def __init__(self, path: str | Path, *, compact: bool = False, foxglove: bool = True) -> None:
        self.path = Path(path)
        self._file = open(self.path, "wb")  # closed in close()
        if compact:
            self._writer = Writer(self._file, compression=CompressionType.ZSTD)
        else:
            self._writer = Writer(
                self._file,
                compression=CompressionType.NONE,
                use_chunking=False,  # each message hits the file on its own: a cut loses little
                index_types=IndexType.NONE,
            )
        self._compact = compact
        self._foxglove = foxglove
        self._writer.start(profile=PROFILE, library=LIBRARY)
        self._writer.flush()
        self._schemas: dict[str, int] = {}
        self._channels: dict[tuple[str, str], int] = {}
        self._sequences: dict[str, int] = {}
        self._lock = threading.Lock()
        self._count = 0
        self._closed = False

    @property
    def count(self) -> int:
        """Number of samples written (derived Foxglove messages not counted)."""
        with self._lock:
            return self._count

    def write(self, key: str, payload: bytes, log_time_ns: int) -> None:
        """Append one sample and flush it to the operating system.

        Parameters
        ----------
        key : str
            Zenoh key the sample arrived on (the MCAP topic).
        payload : bytes
            Raw payload; stored as its message's JSON when that re-encodes to exactly these
            bytes, else as ``pdmp.RawPayload``.
        log_time_ns : int
            Receive time [ns since the Unix epoch].
        """
        self.write_many([(key, payload, log_time_ns)])

    def write_many(self, samples: Iterable[tuple[str, bytes, int]]) -> None:
        """Append samples ``(key, payload, log_time_ns)`` in order, then flush once."""
        records = [record for key, payload, log_time_ns in samples
                   for record in self._records(key, payload, log_time_ns)]
        with self._lock:
            if self._closed:
                raise RuntimeError(f"recording {self.path} is closed")
            for topic, schema_name, metadata, data, log_time_ns in records:
                channel_id = self._channel(topic, schema_name, metadata)
                counted = metadata["pdmp_role"] != ROLE_FOXGLOVE
                sequence = self._sequences.get(topic, 0)
                self._sequences[topic] = sequence + 1
                self._writer.add_message(channel_id=channel_id, log_time=log_time_ns, data=data,
                                         publish_time=log_time_ns, sequence=sequence % 2**32)
                self._count += counted
            if not self._compact:
                self._writer.flush()

    @staticmethod
    def _check(key: Any, payload: Any, log_time_ns: Any) -> None:
        if not isinstance(key, str) or not key:
            raise ValueError(f"key: must be a non-empty str, got {key!r}")
        if not isinstance(payload, bytes | bytearray | memoryview):
            raise ValueError(f"payload: must be bytes, got {type(payload).__name__}")
        if isinstance(log_time_ns, bool) or not isinstance(log_time_ns, int) or log_time_ns < 0:
            raise ValueError(f"log_time_ns: must be an int >= 0, got {log_time_ns!r}")

    def _records(self, key: str, payload: bytes, log_time_ns: int
                 ) -> list[tuple[str, str, dict[str, str], bytes, int]]:
        """The MCAP records of one sample: (topic, schema name, channel metadata, data, time)."""
        self._check(key, payload, log_time_ns)
        payload = bytes(payload)
        raw_metadata = {"pdmp_role": ROLE_RAW, "zenoh_key": key,
                        "pdmp_format_version": FORMAT_VERSION}
        try:
            message = schema.decode(payload)
        except schema.MessageError as error:
            return [(key, mcap_schemas.RAW_SCHEMA_NAME, raw_metadata,
                     mcap_schemas.dumps(mcap_schemas.raw_to_json(payload, str(error))),
                     log_time_ns)]
        cls = type(message)
        # The promise of the format: the JSON gives back these very bytes. The JSON side is exact
        # by construction (repr floats, fields in order; tests/test_bus_recording.py checks it on
        # arbitrary floats), so what is checked here is that the payload is the encoder's own
        # rendering of its message: another encoder may order or space its metadata otherwise.
        if schema.encode(message) != payload:
            return [(key, mcap_schemas.RAW_SCHEMA_NAME, raw_metadata, mcap_schemas.dumps(
                mcap_schemas.raw_to_json(payload, "its JSON form does not re-encode to these "
                                                  "bytes")), log_time_ns)]
        data = mcap_schemas.dumps(mcap_schemas.message_to_json(message))
        records = [(key, mcap_schemas.message_schema_name(cls),
                    {"pdmp_role": ROLE_MESSAGE, "zenoh_key": key,
                     "pdmp_type_version": str(cls.TYPE_VERSION),
                     "pdmp_format_version": FORMAT_VERSION}, data, log_time_ns)]
        if self._foxglove:
            namespace = key.split("/", 1)[0]
            for topic, schema_name, values in mcap_schemas.foxglove_messages(message, log_time_ns,
                                                                             namespace):
                records.append((topic, schema_name, {"pdmp_role": ROLE_FOXGLOVE},
                                mcap_schemas.dumps(values), log_time_ns))
        return records

    def _channel(self, topic: str, schema_name: str, metadata: dict[str, str]) -> int:
        channel_id = self._channels.get((topic, schema_name))
        if channel_id is not None:
            return channel_id
        schema_id = self._schemas.get(schema_name)
        if schema_id is None:
            schema_id = self._writer.register_schema(
                name=schema_name, encoding=SCHEMA_ENCODING,
                data=mcap_schemas.dumps(_json_schema(schema_name)))
            self._schemas[schema_name] = schema_id
        channel_id = self._writer.register_channel(topic=topic, message_encoding=MESSAGE_ENCODING,
                                                   schema_id=schema_id, metadata=metadata)
        self._channels[(topic, schema_name)] = channel_id
        return channel_id

    def close(self) -> None:
        """Write the summary and footer and close the file (idempotent)."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            try:
                self._writer.finish()
            finally:  # a full disk: the file is still closed, the error still raised
                self._file.close()

    def __enter__(self) -> RecordingWriter:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()


def _json_schema(schema_name: str) -> dict[str, Any]:
    if schema_name == mcap_schemas.RAW_SCHEMA_NAME:
        return mcap_schemas.raw_json_schema()
    if schema_name in mcap_schemas.FOXGLOVE_SCHEMAS:
        return mcap_schemas.FOXGLOVE_SCHEMAS[schema_name]
    cls = schema.MESSAGE_TYPES[schema_name.removeprefix(mcap_schemas.SCHEMA_PREFIX)]
    return mcap_schemas.message_json_schema(cls)


class Recorder:
    """Record every sample of the bus matching a key expression.

    The bus callback only queues the raw sample; a thread of the recorder converts and writes
    the queue in batches, so a slow disk or a large trajectory never holds up Zenoh's threads.

    Parameters
    ----------
    path : str or Path
        MCAP file to create.
    bus : Bus, optional
        Bus to tap; when omitted the recorder opens (and closes) its own, with
        :func:`bus.session.session_config`'s defaults.
    key_expr : str
        What to record; default every key of the ``pdmp`` namespace.
    """

    _BATCH: Final = 256

    def __init__(
        self, path: str | Path, bus: Bus | None = None, key_expr: str = keys.everything()
    ) -> None:
        self._owns_bus = bus is None
        self._bus = Bus(session_config()) if bus is None else bus
        self._queue: queue.SimpleQueue[tuple[str, bytes, int] | None] = queue.SimpleQueue()
        try:
            self._writer = RecordingWriter(path)
            self._thread = threading.Thread(target=self._work, name="recorder", daemon=True)
            self._thread.start()
            self._subscription = self._bus.tap(key_expr, self._enqueue)
        except BaseException:
            if self._owns_bus:
                self._bus.close()
            raise
        self.key_expr = key_expr
        self.errors = 0
        self.dropped = 0
        self.failure: str | None = None
        """Why the recording stopped early (e.g. a full disk), or None."""

    def _enqueue(self, key: str, payload: bytes, receive_time_ns: int) -> None:
        self._queue.put((key, payload, receive_time_ns))

    def _work(self) -> None:
        done = False
        while not done:
            batch: list[tuple[str, bytes, int]] = []
            item = self._queue.get()
            while True:
                if item is None:
                    done = True
                    break
                batch.append(item)
                if len(batch) >= self._BATCH:
                    break
                try:
                    item = self._queue.get_nowait()
                except queue.Empty:
                    break
            if not batch:
                continue
            if self.failure is not None:  # the disk is full: drop, do not retry each sample
                self.dropped += len(batch)
                continue
            try:
                self._writer.write_many(batch)
            except OSError as error:
                self.failure = (f"recording {self._writer.path} stopped: "
                                f"{'the disk is full' if error.errno == errno.ENOSPC else error}"
                                f"; it holds the {self._writer.count} messages before "
                                "(`pdmp record-repair` finishes the file)")
                self.dropped += len(batch)
                logger.error("recorder: %s", self.failure)
            except Exception:  # a sample that does not convert: keep recording the rest
                self.errors += 1
                if self.errors <= 3:
                    logger.exception("recorder: could not write %d samples", len(batch))

    @property
    def count(self) -> int:
        """Number of samples recorded (written to the file) so far."""
        return self._writer.count

    def close(self) -> None:
        """Stop recording, write what is queued and finish the file."""
        self._subscription.close()
        self._queue.put(None)
        self._thread.join()
        try:
            self._writer.close()
        except OSError as error:  # never leaves the bus open (a hang at exit, seen)
            if self.failure is None:
                self.failure = f"recording {self._writer.path} could not be finished: {error}"
                logger.error("recorder: %s", self.failure)
        finally:
            if self._owns_bus:
                self._bus.close()

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()


class _ExactReader:
    """File wrapper whose ``read(n)`` returns exactly n bytes or raises ``EndOfFile``.

    The mcap stream reader would otherwise accept a record cut short at the end of a killed
    recording and return its truncated data as if it were whole.
    """

    def __init__(self, stream: IO[bytes]) -> None:
        self._stream = stream

    def read(self, size: int) -> bytes:
        data = self._stream.read(size)
        if len(data) < size:
            raise EndOfFile()
        return data


def read_recording(source: str | Path | IO[bytes]) -> Iterator[tuple[int, str, bytes]]:
    """Iterate over the recorded bus samples, in file (= arrival) order, as binary payloads.

    Works on complete files and on files cut off anywhere (SIGKILL, full disk): it reads
    sequentially without the summary and stops at the first incomplete record. The derived
    Foxglove topics are skipped.

    Parameters
    ----------
    source : str or Path or binary stream
        MCAP file written by :class:`RecordingWriter`, or a readable binary stream of one
        (read from its current position; not closed).

    Yields
    ------
    log_time_ns : int
        Receive time [ns since the Unix epoch].
    key : str
        Zenoh key.
    payload : bytes
        The payload exactly as received (re-encoded from its JSON, bit for bit).

    Raises
    ------
    ValueError
        If the data is not an MCAP file, is a recording of the former ``pdmp-bin/1`` format
        (the message names the ``convert`` command), or holds a channel or message this reader
        does not know.
    """
    for log_time_ns, key, kind, data in _iter_records(source):
        if kind == ROLE_MESSAGE or kind == ROLE_RAW:
            yield log_time_ns, key, data
        elif kind == LEGACY_MESSAGE_ENCODING:
            raise ValueError(
                f"{_name(source)} is a recording of the former {LEGACY_MESSAGE_ENCODING} format, "
                "which standard MCAP tools cannot decode; convert it once with "
                "`python -m bus.recording convert OLD.mcap NEW.mcap`")


def _name(source: str | Path | IO[bytes]) -> str:
    return str(source) if isinstance(source, str | Path) else "stream"


def _iter_records(source: str | Path | IO[bytes]) -> Iterator[tuple[int, str, str, bytes]]:
    """(log time, key, kind, payload) of every bus sample; kind is ``message``, ``raw`` or, for
    the former format, its message encoding (payload = the raw bytes)."""
    if isinstance(source, str | Path):
        with open(source, "rb") as stream:
            yield from _read_stream(stream, str(source))
    else:
        yield from _read_stream(source, "stream")


def _read_stream(stream: IO[bytes], name: str) -> Iterator[tuple[int, str, str, bytes]]:
    reader = NonSeekingReader(_ExactReader(stream))  # type: ignore[arg-type]
    messages = reader.iter_messages(log_time_order=False)
    while True:
        try:
            record_schema, channel, message = next(messages)
        except StopIteration:
            return
        except EndOfFile:
            return  # the recording was cut off here
        except McapError as error:
            raise ValueError(f"{name}: not a readable MCAP recording: {error}") from None
        if channel.message_encoding == LEGACY_MESSAGE_ENCODING:
            yield message.log_time, channel.topic, LEGACY_MESSAGE_ENCODING, message.data
            continue
        role = channel.metadata.get("pdmp_role")
        if role == ROLE_FOXGLOVE:
            continue
        if role not in (ROLE_MESSAGE, ROLE_RAW) or channel.message_encoding != MESSAGE_ENCODING:
            raise ValueError(
                f"{name}: channel {channel.topic!r} (message encoding "
                f"{channel.message_encoding!r}, role {role!r}) is not one of a pdmp recording")
        key = channel.metadata.get("zenoh_key", channel.topic)
        where = f"{name}: message {message.sequence} on {key!r}"
        try:
            values = json.loads(message.data)
        except (UnicodeDecodeError, json.JSONDecodeError) as error:
            raise ValueError(f"{where}: not JSON ({error})") from None
        if role == ROLE_RAW:
            try:
                yield message.log_time, key, ROLE_RAW, mcap_schemas.raw_from_json(values)
            except ValueError as error:
                raise ValueError(f"{where}: {error}") from None
            continue
        schema_name = record_schema.name if record_schema is not None else ""
        type_name = schema_name.removeprefix(mcap_schemas.SCHEMA_PREFIX)
        cls = schema.MESSAGE_TYPES.get(type_name)
        if cls is None:
            raise ValueError(f"{where}: unknown schema {schema_name!r}")
        version = channel.metadata.get("pdmp_type_version", "")
        if version != str(cls.TYPE_VERSION):
            raise ValueError(f"{where}: {type_name} type version {version!r}; this reader knows "
                             f"version {cls.TYPE_VERSION}")
        try:
            payload = schema.encode(mcap_schemas.message_from_json(type_name, values))
        except schema.MessageError as error:
            raise ValueError(f"{where}: {error}") from None
        yield message.log_time, key, ROLE_MESSAGE, payload


def convert(source: str | Path, output: str | Path, *, compact: bool = True,
            foxglove: bool = True) -> int:
    """Rewrite a recording (of the former ``pdmp-bin/1`` format, or of this one) in this format.

    Parameters
    ----------
    source, output : str or Path
        Recording to read and file to write (must differ).
    compact : bool
        zstd-compressed chunks (default) instead of the crash-safe live layout.
    foxglove : bool
        Write the derived Foxglove topics.

    Returns
    -------
    int
        Number of samples written.

    Raises
    ------
    ValueError
        Same file, or a source that is not a readable recording.
    """
    source, output = Path(source), Path(output)
    if not source.is_file():
        raise ValueError(f"convert: no such recording {source}")
    if output.exists() and output.resolve() == source.resolve():
        raise ValueError(f"convert output: must be another file than the source, got {output}")
    with RecordingWriter(output, compact=compact, foxglove=foxglove) as writer:
        batch = []
        for log_time_ns, key, _kind, payload in _iter_records(source):
            batch.append((key, payload, log_time_ns))
            if len(batch) >= 512:
                writer.write_many(batch)
                batch = []
        writer.write_many(batch)
        return writer.count


def repair(source: str | Path, output: str | Path | None = None) -> int:
    """Make a recording cut by a crash (SIGKILL, power loss) readable by any MCAP reader.

    A live recording is valid up to its last flushed message but has no summary and footer, so
    the stock ``mcap`` reader refuses it. This rewrites every complete message (a record cut in
    half is dropped) into a finished file, in place unless ``output`` is given; the original is
    replaced only once the repaired copy is complete.

    Returns
    -------
    int
        Number of samples kept.
    """
    source = Path(source)
    if not source.is_file():
        raise ValueError(f"repair: no such recording {source}")
    target = source if output is None else Path(output)
    staging = target.with_name(f".{target.name}.repair.tmp")
    try:
        count = convert(source, staging, compact=False)
        os.replace(staging, target)
    finally:
        staging.unlink(missing_ok=True)
    return count


def _matches(patterns: Sequence[zenoh.KeyExpr] | None, key: str) -> bool:
    if patterns is None:
        return True
    key_expr = zenoh.KeyExpr(key)
    return any(pattern.intersects(key_expr) for pattern in patterns)


class Player:
    """Republish a recording on the bus, byte for byte, on the recorded keys.

    Downstream nodes see the same keys, payloads and Zenoh encoding as live traffic.

    Parameters
    ----------
    path : str or Path
        Recording to play.
    bus : Bus
        Bus to publish on.
    patterns : sequence of str, optional
        Only keys intersecting one of these key expressions are played (default: all).
    speed : float or None
        Playback speed factor (2.0 = twice as fast as recorded; gaps follow the recorded
        receive times), or None to publish as fast as possible.
    """

    def __init__(
        self,
        path: str | Path,
        bus: Bus,
        patterns: Sequence[str] | None = None,
        speed: float | None = 1.0,
    ) -> None:
        speed = positive_number_or_none(speed, "speed")
        if isinstance(patterns, str):
            raise ValueError(f"patterns: must be a sequence of key expressions, "
                             f"got one str {patterns!r}")
        self.path = Path(path)
        if not self.path.is_file():
            raise ValueError(f"recording {str(self.path)!r} does not exist")
        self._bus = bus
        self._speed = speed
        try:
            self._patterns = (
                None if patterns is None else [zenoh.KeyExpr(pattern) for pattern in patterns]
            )
        except zenoh.ZError as error:
            raise ValueError(f"invalid key expression in patterns: {error}") from None

    def play(self, stop: threading.Event | None = None) -> int:
        """Publish the selected messages in recorded order; block until done.

        Parameters
        ----------
        stop : threading.Event, optional
            Set it to stop early.

        Returns
        -------
        int
            Number of messages published.
        """
        published = 0
        first_log_time_ns: int | None = None
        start = time.monotonic()
        for log_time_ns, key, payload in read_recording(self.path):
            if stop is not None and stop.is_set():
                break
            if not _matches(self._patterns, key):
                continue
            if self._speed is not None:
                if first_log_time_ns is None:
                    first_log_time_ns = log_time_ns
                due = start + max(0, log_time_ns - first_log_time_ns) * 1e-9 / self._speed
                delay = due - time.monotonic()
                if delay > 0.0:
                    if stop is None:
                        time.sleep(delay)
                    elif stop.wait(delay):
                        break
            # Block instead of dropping under congestion: a replay must be complete.
            self._bus.publish_raw(key, payload, block=True)
            published += 1
        return published


def main(argv: Sequence[str] | None = None) -> int:
    """Command line: ``record`` until SIGINT/SIGTERM, ``play`` or ``convert`` a recording."""
    parser = argparse.ArgumentParser(
        prog="python -m bus.recording",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    commands = parser.add_subparsers(dest="command", required=True)
    record = commands.add_parser("record", help="record the bus to an MCAP file")
    record.add_argument("path")
    record.add_argument("--key-expr", default=keys.everything())
    play = commands.add_parser("play", help="replay an MCAP recording on the bus")
    play.add_argument("path")
    play.add_argument("--speed", type=float, default=1.0)
    play.add_argument("--fast", action="store_true", help="as fast as possible")
    play.add_argument("--only", nargs="+", default=None, metavar="KEY_EXPR")
    rewrite = commands.add_parser("convert", help="rewrite a recording (e.g. of the former "
                                                  "pdmp-bin/1 format) in this format")
    rewrite.add_argument("source")
    rewrite.add_argument("output")
    rewrite.add_argument("--crash-safe", action="store_true",
                         help="unchunked and uncompressed, like a live recording")
    rewrite.add_argument("--no-foxglove", action="store_true",
                         help="without the derived Foxglove topics")
    mend = commands.add_parser("repair", help="finish a recording cut by a crash so that any "
                                              "MCAP reader reads it")
    mend.add_argument("source")
    mend.add_argument("output", nargs="?", default=None, help="default: repair in place")
    arguments = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")

    if arguments.command == "repair":
        try:
            count = repair(arguments.source, arguments.output)
        except ValueError as error:
            parser.exit(2, f"error: {error}\n")
        print(f"repaired: {count} messages in {arguments.output or arguments.source}",
              flush=True)
        return 0

    if arguments.command == "convert":
        try:
            count = convert(arguments.source, arguments.output,
                            compact=not arguments.crash_safe, foxglove=not arguments.no_foxglove)
        except ValueError as error:
            parser.exit(2, f"error: {error}\n")
        print(f"converted {count} messages to {arguments.output}", flush=True)
        return 0
    stop = threading.Event()
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda *_: stop.set())
    with Bus(session_config()) as bus:
        if arguments.command == "record":
            with Recorder(arguments.path, bus, arguments.key_expr) as recorder:
                print(f"recording {arguments.key_expr} to {arguments.path}", flush=True)
                stop.wait()
                logger.info("recorded %d messages", recorder.count)
        else:
            speed = None if arguments.fast else arguments.speed
            count = Player(arguments.path, bus, arguments.only, speed).play(stop)
            logger.info("played %d messages", count)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
