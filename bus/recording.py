"""Record the stack's traffic to an MCAP file, read it back, and replay it on the bus.

File layout: a standard MCAP file (``mcap`` package) with one schema, registered once, whose
data is the documentation of the wire format (``bus.schema``'s docstring); one channel per
Zenoh key (topic = key, message encoding :data:`bus.schema.MESSAGE_ENCODING`); one MCAP message
per received sample, holding the payload bytes unchanged, with ``log_time`` = ``publish_time``
= receive time [ns since the Unix epoch] and a per-channel sequence number.

Crash safety: messages are written unchunked and uncompressed, and the file is flushed after
every message, so a recorder killed with SIGKILL leaves a file that is valid up to the last
flushed message; only the summary and footer are missing. :func:`read_recording` reads such a
file sequentially, without the summary, and stops cleanly at the cut (a record cut in half is
discarded). A recorder that is closed normally writes the summary and footer, so any MCAP tool
reads the file.

Command line::

    python -m bus.recording record run.mcap [--key-expr 'pdmp/**']
    python -m bus.recording play run.mcap [--speed 2 | --fast] [--only 'pdmp/robot/*/state' ...]
"""

from __future__ import annotations

import argparse
import logging
import math
import signal
import threading
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import IO, Final

import zenoh
from mcap.exceptions import EndOfFile, McapError
from mcap.reader import NonSeekingReader
from mcap.writer import CompressionType, IndexType, Writer

from bus import keys, schema
from bus.node import Bus
from bus.session import session_config

logger = logging.getLogger(__name__)

SCHEMA_NAME: Final = "pdmp.bus.schema"
SCHEMA_ENCODING: Final = "pdmp-bin-doc"
"""Custom MCAP schema encoding: the schema data is the text documentation of the format."""
PROFILE: Final = "pdmp"
LIBRARY: Final = "pdmp-stack bus.recording"


class RecordingWriter:
    """Append raw samples to an MCAP file, flushing each one (thread-safe).

    Parameters
    ----------
    path : str or Path
        File to create (overwritten).
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._file = open(self.path, "wb")  # closed in close()
        self._writer = Writer(
            self._file,
            compression=CompressionType.NONE,
            use_chunking=False,  # each message hits the file on its own: a cut loses at most one
            index_types=IndexType.NONE,
        )
        self._writer.start(profile=PROFILE, library=LIBRARY)
        self._schema_id = self._writer.register_schema(
            name=SCHEMA_NAME,
            encoding=SCHEMA_ENCODING,
            data=(schema.__doc__ or "").encode("utf-8"),
        )
        self._writer.flush()
        self._channels: dict[str, int] = {}
        self._sequences: dict[str, int] = {}
        self._lock = threading.Lock()
        self._count = 0
        self._closed = False

    @property
    def count(self) -> int:
        """Number of messages written."""
        with self._lock:
            return self._count

    def write(self, key: str, payload: bytes, log_time_ns: int) -> None:
        """Append one sample and flush it to the operating system.

        Parameters
        ----------
        key : str
            Zenoh key the sample arrived on (the MCAP topic).
        payload : bytes
            Raw payload, stored unchanged.
        log_time_ns : int
            Receive time [ns since the Unix epoch].
        """
        if not isinstance(key, str) or not key:
            raise ValueError(f"key must be a non-empty str, got {key!r}")
        if not isinstance(payload, bytes | bytearray | memoryview):
            raise ValueError(f"payload must be bytes, got {type(payload).__name__}")
        if isinstance(log_time_ns, bool) or not isinstance(log_time_ns, int) or log_time_ns < 0:
            raise ValueError(f"log_time_ns must be an int >= 0, got {log_time_ns!r}")
        with self._lock:
            if self._closed:
                raise RuntimeError(f"recording {self.path} is closed")
            channel_id = self._channels.get(key)
            if channel_id is None:
                channel_id = self._writer.register_channel(
                    topic=key,
                    message_encoding=schema.MESSAGE_ENCODING,
                    schema_id=self._schema_id,
                    metadata={"zenoh_key": key},
                )
                self._channels[key] = channel_id
            sequence = self._sequences.get(key, 0)
            self._sequences[key] = sequence + 1
            self._writer.add_message(
                channel_id=channel_id,
                log_time=log_time_ns,
                data=bytes(payload),
                publish_time=log_time_ns,
                sequence=sequence % 2**32,
            )
            self._writer.flush()
            self._count += 1

    def close(self) -> None:
        """Write the summary and footer and close the file (idempotent)."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            self._writer.finish()
            self._file.close()

    def __enter__(self) -> RecordingWriter:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()


class Recorder:
    """Record every sample of the bus matching a key expression.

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

    def __init__(
        self, path: str | Path, bus: Bus | None = None, key_expr: str = keys.everything()
    ) -> None:
        self._owns_bus = bus is None
        self._bus = Bus(session_config()) if bus is None else bus
        try:
            self._writer = RecordingWriter(path)
            self._subscription = self._bus.tap(key_expr, self._writer.write)
        except BaseException:
            if self._owns_bus:
                self._bus.close()
            raise
        self.key_expr = key_expr

    @property
    def count(self) -> int:
        """Number of samples recorded so far."""
        return self._writer.count

    def close(self) -> None:
        """Stop recording and finish the file."""
        self._subscription.close()
        self._writer.close()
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
    """Iterate over the messages of a recording, in file (= arrival) order.

    Works on complete files and on files cut off anywhere (SIGKILL, full disk): it reads
    sequentially without the summary and stops at the first incomplete record.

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
        Raw payload, as received.

    Raises
    ------
    ValueError
        If the data is not an MCAP file or a channel uses another message encoding.
    """
    if isinstance(source, str | Path):
        with open(source, "rb") as stream:
            yield from _read_stream(stream, str(source))
    else:
        yield from _read_stream(source, "stream")


def _read_stream(stream: IO[bytes], name: str) -> Iterator[tuple[int, str, bytes]]:
    reader = NonSeekingReader(_ExactReader(stream))  # type: ignore[arg-type]
    messages = reader.iter_messages(log_time_order=False)
    while True:
        try:
            _schema, channel, message = next(messages)
        except StopIteration:
            return
        except EndOfFile:
            return  # the recording was cut off here
        except McapError as error:
            raise ValueError(f"{name}: not a readable MCAP recording: {error}") from None
        if channel.message_encoding != schema.MESSAGE_ENCODING:
            raise ValueError(
                f"{name}: channel {channel.topic!r} has message encoding "
                f"{channel.message_encoding!r}, expected {schema.MESSAGE_ENCODING!r}"
            )
        yield message.log_time, channel.topic, message.data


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
        if speed is not None and (
            isinstance(speed, bool)
            or not isinstance(speed, int | float)
            or not math.isfinite(speed)
            or speed <= 0.0
        ):
            raise ValueError(f"speed must be a finite number > 0 or None, got {speed!r}")
        if isinstance(patterns, str):
            raise ValueError("patterns must be a sequence of key expressions, not one str")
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
    """Command line: ``record`` until SIGINT/SIGTERM, or ``play`` a recording."""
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
    arguments = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")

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
