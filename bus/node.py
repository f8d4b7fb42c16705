"""Typed publish/subscribe over one Zenoh session.

``Bus`` opens a session, encodes messages on :meth:`Bus.publish` and decodes them for
:meth:`Bus.subscribe` callbacks. A payload that does not decode, has the wrong type for the
subscription or an unsupported version is logged (``logging.warning`` with the key and the
reason), counted in :attr:`Bus.dropped` and dropped; it never raises into Zenoh's thread. An
exception raised by a user callback is logged with its traceback and counted in
:attr:`Bus.callback_errors`. :meth:`Bus.tap` hands every raw sample (key, payload bytes,
receive time) to a recorder.

Callbacks run on Zenoh's threads: keep them short and thread-safe.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any, Final

import zenoh

from bus import schema
from bus.schema import Message, MessageError
from bus.session import session_config

logger = logging.getLogger(__name__)

ZENOH_ENCODING: Final = f"application/octet-stream;{schema.MESSAGE_ENCODING}"
"""Zenoh encoding set on every payload of the stack (live and replayed alike)."""

MessageCallback = Callable[[Message], None]
FlatCallback = Callable[[Message, float, tuple[float, ...]], None]
"""``callback(like, stamp, values)`` of :meth:`Bus.subscribe_flat`."""
TapCallback = Callable[[str, bytes, int], None]
"""``tap(key, payload, receive_time_ns)``; ``receive_time_ns`` is ``time.time_ns()``."""


class Subscription:
    """Handle of one subscription; :meth:`close` undeclares it (also done by ``Bus.close``).

    Attributes
    ----------
    key_expr : str
        The key expression subscribed to.
    callbacks : int
        Samples handled so far (a :meth:`Bus.subscribe` subscription: decoded or dropped).
    callback_cpu_s : float
        CPU time of the thread that handled them, summed over :attr:`callbacks`: decoding,
        the callback and what it publishes (``time.thread_time``), seconds. Zenoh's own
        receiving and sending threads are not in it.
    """

    def __init__(self, subscriber: Any, key_expr: str) -> None:
        self._subscriber = subscriber
        self._lock = threading.Lock()
        self._closed = False
        self.key_expr = key_expr
        self.callbacks = 0
        self.callback_cpu_s = 0.0

    def close(self) -> None:
        """Stop receiving (idempotent)."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
        self._subscriber.undeclare()


class PolledSubscription(Subscription):
    """A subscription without a callback thread: samples wait in a ring of the newest
    ``capacity`` (the oldest dropped when full; Zenoh never blocks on it) until :meth:`poll`.

    For an input read only when another one arrives (an agent reads the planner's heartbeats
    when it answers a state): one thread wakes per cycle instead of two.
    """

    def __init__(self, subscriber: Any, key_expr: str, bus: Bus,
                 msg_type: type[Message] | None) -> None:
        super().__init__(subscriber, key_expr)
        self._bus = bus
        self._msg_type = msg_type
        self._polling = threading.Lock()  # one thread at a time on the Zenoh object

    def poll(self, callback: MessageCallback) -> int:
        """Call ``callback(message)`` for every valid message waiting, oldest first, in this
        thread; returns how many. Malformed or mistyped payloads are logged, counted in
        :attr:`Bus.dropped` and skipped, as for :meth:`Bus.subscribe`; exceptions of
        ``callback`` propagate."""
        return self._poll(callback, flat=False)

    def poll_flat(self, callback: FlatCallback) -> int:
        """:meth:`poll` with every message in the flat form of :func:`bus.schema.decode_flat`
        (``callback(like, stamp, values)``, as :meth:`Bus.subscribe_flat`)."""
        return self._poll(callback, flat=True)

    def _poll(self, callback: Callable[..., None], flat: bool) -> int:
        count = 0
        put, msg_type = zenoh.SampleKind.PUT, self._msg_type
        decode = schema.decode_flat if flat else schema.decode
        with self._polling:
            if self._closed:  # none after close
                return 0
            receive = self._subscriber.try_recv
            while (sample := receive()) is not None:
                if sample.kind != put:
                    continue
                decoded = self._bus._checked(sample, decode, msg_type, flat)
                if decoded is None:
                    continue
                if flat:
                    callback(*decoded)
                else:
                    callback(decoded)
                count += 1
        return count

    def close(self) -> None:
        """Stop receiving (idempotent; waits for a :meth:`poll` under way)."""
        with self._polling:
            super().close()


class Bus:
    """A Zenoh session with typed publishers and subscribers.

    Parameters
    ----------
    config : zenoh.Config, optional
        Session configuration, e.g. from :func:`bus.session.session_config` (its default when
        omitted).

    Examples
    --------
    >>> with Bus(session_config()) as bus:                      # doctest: +SKIP
    ...     bus.subscribe(keys.wildcard("robot", "state"), on_state, schema.RobotState)
    ...     bus.publish(keys.robot_state("r1"), state)
    """

    def __init__(self, config: zenoh.Config | None = None) -> None:
        self._session = zenoh.open(session_config() if config is None else config)
        # zenoh-python publishers must not be used by two threads at once ("Already borrowed"):
        # each has its own lock, so any thread may publish on any key
        self._publishers: dict[tuple[str, bool], tuple[Any, threading.Lock]] = {}
        self._subscriptions: list[Subscription] = []
        self._lock = threading.Lock()
        self._dropped = 0
        self._callback_errors = 0
        self._closed = False
        # The process's declared keys (stack file), once :meth:`declare_graph` is called.
        self._inputs: list[tuple[str, ...]] | None = None
        self._outputs: list[tuple[str, ...]] | None = None
        self._allowed_outputs: set[str] = set()
        self._key_types: dict[str, type[Message]] = {}

    def declare_graph(self, inputs: Sequence[str], outputs: Sequence[str]) -> None:
        """Hold this bus to one process's declared keys (absolute key expressions).

        From then on :meth:`publish` refuses a key that no output includes and
        :meth:`subscribe` / :meth:`tap` a key expression that no input includes, so a node
        reads and writes only what its stack file says (the stack file is the graph).

        Raises
        ------
        ValueError
            An invalid key expression.
        """
        for expression in (*inputs, *outputs):
            try:
                zenoh.KeyExpr(expression)
            except zenoh.ZError as error:
                raise ValueError(f"invalid declared key {expression!r}: {error}") from None
        # Plain tuples, not zenoh.KeyExpr: those must not be used by two threads at once.
        self._inputs = [tuple(expression.split("/")) for expression in inputs]
        self._outputs = [tuple(expression.split("/")) for expression in outputs]
        self._allowed_outputs = set()

    def _check_output(self, key: str) -> None:
        if self._outputs is None or key in self._allowed_outputs:
            return
        chunks = tuple(key.split("/"))
        if not any(key_includes(output, chunks) for output in self._outputs):
            raise ValueError(f"key {key!r} is not an output this process declares "
                             f"({['/'.join(output) for output in self._outputs]})")
        self._allowed_outputs.add(key)  # a set's add is atomic under the GIL

    def _check_input(self, key_expr: str) -> None:
        chunks = tuple(key_expr.split("/"))
        if self._inputs is not None and not any(
                key_includes(declared, chunks) for declared in self._inputs):
            raise ValueError(f"key expression {key_expr!r} is not an input this process "
                             f"declares ({['/'.join(declared) for declared in self._inputs]})")

    # ------------------------------------------------------------ lifecycle

    def __enter__(self) -> Bus:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Undeclare everything and close the session (idempotent)."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            publishers = list(self._publishers.values())
            subscriptions = list(self._subscriptions)
            self._publishers.clear()
            self._subscriptions.clear()
        for subscription in subscriptions:
            subscription.close()
        for publisher, lock in publishers:
            with lock:  # undeclaring while another thread puts: "Already borrowed"
                try:
                    publisher.undeclare()
                except RuntimeError:
                    # still borrowed by a matching listener of wait_for_subscribers (a node
                    # failing during start-up): closing the session below undeclares it, and
                    # the error that brought us here must not be masked
                    logger.debug("publisher still in use at close; left to the session")
        self._session.close()

    @property
    def session(self) -> zenoh.Session:
        """The underlying Zenoh session (for queries, liveliness, ...)."""
        return self._session

    @property
    def dropped(self) -> int:
        """Number of received payloads dropped as malformed, of the wrong type or version."""
        with self._lock:
            return self._dropped

    @property
    def callback_errors(self) -> int:
        """Number of exceptions raised by subscriber callbacks (logged, not propagated)."""
        with self._lock:
            return self._callback_errors

    # ------------------------------------------------------------ publishing

    def _publisher(self, key: str, block: bool) -> tuple[Any, threading.Lock]:
        with self._lock:
            if self._closed:
                raise RuntimeError("bus is closed")
            entry = self._publishers.get((key, block))
            if entry is None:
                publisher = self._session.declare_publisher(
                    key,
                    encoding=zenoh.Encoding(ZENOH_ENCODING),
                    congestion_control=(
                        zenoh.CongestionControl.BLOCK if block else zenoh.CongestionControl.DROP
                    ),
                )
                entry = (publisher, threading.Lock())
                self._publishers[(key, block)] = entry
            return entry

    def publish(self, key: str, message: Message, *, block: bool = False) -> None:
        """Encode and publish a message.

        Parameters
        ----------
        key : str
            Concrete key from :mod:`bus.keys`; the message type must be the one the key's
            stream carries (``bus.schema.STREAM_TYPES``).
        message : Message
            The message (validated by :func:`bus.schema.encode`).
        block : bool
            If True, wait for the transmission queue instead of dropping under congestion
            (for recordings replayed as fast as possible, and messages that must arrive).

        Raises
        ------
        ValueError
            Invalid key, key/type mismatch, or invalid message (``MessageError``).
        """
        expected = self._key_types.get(key)
        if expected is None:  # checked once per key (a node publishes on a few keys, often)
            expected = schema.message_type_for_key(key)
            self._key_types[key] = expected
        if type(message) is not expected:
            raise ValueError(
                f"key {key!r} carries {expected.__name__}, got {type(message).__name__}"
            )
        self._check_output(key)
        self._put(key, schema.encode(message), block)

    def _put(self, key: str, payload: bytes, block: bool) -> None:
        entry = self._publishers.get((key, block))  # a dict read is atomic; declaring locks
        publisher, lock = entry if entry is not None else self._publisher(key, block)
        with lock:
            if self._closed:  # closed while this thread waited for the lock
                raise RuntimeError("bus is closed")
            publisher.put(payload)

    def publish_raw(self, key: str, payload: bytes, *, block: bool = False) -> None:
        """Publish an already encoded payload unchanged (used by the recording player).

        ``key`` must be a concrete key expression (no wildcard); the payload is not checked.
        """
        if not isinstance(payload, bytes | bytearray | memoryview):
            raise ValueError(f"payload: must be bytes, got {type(payload).__name__}")
        if any(c in key for c in "*$") or not key:
            raise ValueError(f"key: must be concrete (no wildcard), got {key!r}")
        self._check_output(key)
        self._put(key, bytes(payload), block)

    def wait_for_subscribers(self, key: str, timeout_s: float) -> bool:
        """Wait until some subscriber (local or remote) matches ``key``.

        Uses Zenoh's matching notification (``Publisher.matching_status`` is a
        ``MatchingStatus`` object, not a bool, whatever its type stub says).

        Parameters
        ----------
        key : str
            Concrete key to publish on.
        timeout_s : float
            Longest wait [s].

        Returns
        -------
        bool
            True if a matching subscriber exists, False on timeout.
        """
        publisher, _ = self._publisher(key, False)
        matched = threading.Event()
        listener = publisher.declare_matching_listener(
            lambda status: matched.set() if status.matching else None
        )
        try:
            return matched.wait(timeout_s)
        finally:
            listener.undeclare()

    # ------------------------------------------------------------ subscribing

    def _checked(self, sample: zenoh.Sample, decode: Callable[[bytes], Any],
                 msg_type: type[Message] | None, flat: bool) -> Any:
        """A sample decoded (a message, or with ``flat`` the ``(like, stamp, values)`` of
        :func:`bus.schema.decode_flat`); None for a malformed one or one of another type than
        ``msg_type``, which is logged and counted as dropped."""
        try:
            decoded = decode(sample.payload.to_bytes())
        except MessageError as error:
            self._count_drop(str(sample.key_expr), str(error))
            return None
        message = decoded[0] if flat else decoded
        if msg_type is not None and type(message) is not msg_type:
            self._count_drop(str(sample.key_expr),
                             f"expected {msg_type.TYPE_NAME}, got {type(message).TYPE_NAME}")
            return None
        return decoded

    def _count_drop(self, key: str, reason: str) -> None:
        with self._lock:
            self._dropped += 1
        logger.warning("dropped message on %s: %s", key, reason)

    def subscribe(
        self,
        key_expr: str,
        callback: MessageCallback,
        msg_type: type[Message] | None = None,
    ) -> Subscription:
        """Call ``callback(message)`` for every valid message on ``key_expr``.

        Parameters
        ----------
        key_expr : str
            Key or key expression, e.g. ``keys.wildcard("robot", "state")``.
        callback : callable
            Receives the decoded :class:`~bus.schema.Message`; runs on a Zenoh thread.
        msg_type : type, optional
            Expected message type; other types are dropped (and counted). None accepts any.

        Returns
        -------
        Subscription
            Handle to stop the subscription.
        """
        return self._subscribe(key_expr, callback, msg_type, flat=False)

    def subscribe_flat(
        self,
        key_expr: str,
        callback: FlatCallback,
        msg_type: type[Message] | None = None,
    ) -> Subscription:
        """As :meth:`subscribe`, with every message in the flat form of
        :func:`bus.schema.decode_flat`: ``callback(like, stamp, values)`` (``like`` carries the
        type and scalar fields and is shared: never change it). For small messages at a high
        rate (an agent's states): no array is built, and the checks are the same."""
        return self._subscribe(key_expr, callback, msg_type, flat=True)

    def _subscribe(self, key_expr: str, callback: Callable[..., None],
                   msg_type: type[Message] | None, flat: bool) -> Subscription:
        if msg_type is not None and msg_type not in schema.MESSAGE_TYPES.values():
            raise ValueError(f"msg_type: must be a bus.schema message type, got {msg_type!r}")
        if not callable(callback):
            raise ValueError("callback: must be callable")

        put, cpu_time = zenoh.SampleKind.PUT, time.thread_time
        decode = schema.decode_flat if flat else schema.decode
        handled: list[Subscription] = []  # the handle, once declared (for its CPU account)

        def on_sample(sample: zenoh.Sample) -> None:
            # runs for every sample: the key is made a string only when something is reported
            if sample.kind != put:
                return
            started = cpu_time()
            try:
                handle(sample)
            finally:
                if handled:  # a figure, not a count that decides: no lock on the sums
                    handled[0].callbacks += 1
                    handled[0].callback_cpu_s += cpu_time() - started

        def handle(sample: zenoh.Sample) -> None:
            decoded = self._checked(sample, decode, msg_type, flat)
            if decoded is None:
                return
            try:
                if flat:
                    callback(*decoded)
                else:
                    callback(decoded)
            except Exception:  # never raise into Zenoh's thread
                with self._lock:
                    self._callback_errors += 1
                logger.exception("subscriber callback for %s raised", str(sample.key_expr))

        subscription = self._declare(key_expr, on_sample)
        handled.append(subscription)
        return subscription

    def subscribe_polled(self, key_expr: str, msg_type: type[Message] | None = None,
                         capacity: int = 256) -> PolledSubscription:
        """Subscribe without a callback: messages wait (the newest ``capacity``) until
        :meth:`PolledSubscription.poll` (see there; otherwise as :meth:`subscribe`)."""
        if msg_type is not None and msg_type not in schema.MESSAGE_TYPES.values():
            raise ValueError(f"msg_type: must be a bus.schema message type, got {msg_type!r}")
        if isinstance(capacity, bool) or not isinstance(capacity, int) or capacity < 1:
            raise ValueError(f"capacity: must be an int >= 1, got {capacity!r}")
        try:
            key = zenoh.KeyExpr(key_expr)
        except zenoh.ZError as error:
            raise ValueError(f"invalid key expression {key_expr!r}: {error}") from None
        self._check_input(key_expr)
        with self._lock:
            if self._closed:
                raise RuntimeError("bus is closed")
            subscription = PolledSubscription(
                self._session.declare_subscriber(key, zenoh.handlers.RingChannel(capacity)),
                key_expr, self, msg_type)
            self._subscriptions.append(subscription)
        return subscription

    def tap(self, key_expr: str, callback: TapCallback) -> Subscription:
        """Call ``callback(key, payload, receive_time_ns)`` for every raw sample, valid or not.

        Parameters
        ----------
        key_expr : str
            E.g. ``keys.everything()``.
        callback : callable
            ``(key: str, payload: bytes, receive_time_ns: int) -> None``; exceptions are logged
            and counted in :attr:`callback_errors`.
        """
        return self._tap(key_expr, callback, None, check=True)

    def tap_inputs(self, key_expr: str, callback: TapCallback) -> Subscription:
        """:meth:`tap` of one wide key expression (e.g. ``keys.everything()``) that passes on
        only the keys the declared inputs include (everything before :meth:`declare_graph`).

        One subscription keeps the arrival order across all of a node's inputs, which separate
        subscriptions do not; the filter keeps the node to its declared graph.
        """
        return self._tap(key_expr, callback, self._inputs, check=False)

    def _tap(self, key_expr: str, callback: TapCallback, inputs: list[tuple[str, ...]] | None,
             check: bool) -> Subscription:
        if not callable(callback):
            raise ValueError("callback: must be callable")

        def on_sample(sample: zenoh.Sample) -> None:
            receive_time_ns = time.time_ns()
            if sample.kind != zenoh.SampleKind.PUT:
                return
            key = str(sample.key_expr)
            if inputs is not None and not any(
                    key_includes(declared, key.split("/")) for declared in inputs):
                return  # not an input of this process (a secured router never sends it)
            try:
                callback(key, sample.payload.to_bytes(), receive_time_ns)
            except Exception:  # never raise into Zenoh's thread
                with self._lock:
                    self._callback_errors += 1
                logger.exception("tap callback for %s raised", key)

        return self._declare(key_expr, on_sample, check=check)

    def _declare(self, key_expr: str, on_sample: Callable[[zenoh.Sample], None],
                 check: bool = True) -> Subscription:
        try:
            key = zenoh.KeyExpr(key_expr)
        except zenoh.ZError as error:
            raise ValueError(f"invalid key expression {key_expr!r}: {error}") from None
        if check:
            self._check_input(key_expr)
        with self._lock:
            if self._closed:
                raise RuntimeError("bus is closed")
            subscription = Subscription(self._session.declare_subscriber(key, on_sample), key_expr)
            self._subscriptions.append(subscription)
        return subscription


def key_includes(declared: Sequence[str], chunks: Sequence[str]) -> bool:
    """Whether key expression ``declared`` includes ``chunks`` (both split at ``/``).

    ``*`` stands for any one chunk (so it includes ``*`` too), ``**`` for any number of chunks
    (zero or more), as in Zenoh's key expressions.
    """
    if not declared:
        return not chunks
    head, rest = declared[0], declared[1:]
    if head == "**":
        return any(key_includes(rest, chunks[index:]) for index in range(len(chunks) + 1))
    if not chunks or chunks[0] == "**":
        return False
    if head == "*" or head == chunks[0]:
        return key_includes(rest, chunks[1:])
    return False
