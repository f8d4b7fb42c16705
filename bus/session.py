"""Zenoh session configuration for every process of the stack.

Default: peers on loopback, no router, any number of processes started in any order
---------------------------------------------------------------------------------------
Every process gets the same configuration (:func:`rendezvous_endpoints`)::

    mode:    peer            scouting: multicast OFF, gossip ON (one hop)
    listen:  tcp/127.0.0.1:<P>#exit_on_failure=false   (the rendezvous port P)
             tcp/127.0.0.1:0                           (a free port of its own)
    connect: tcp/127.0.0.1:<P>                         (retried forever)

The first process to start binds the rendezvous port ``P`` (default :data:`DEFAULT_PEER_PORT`);
for the others that bind fails, which ``exit_on_failure=false`` makes harmless. Every process
also listens on a port of its own (``:0`` makes the OS pick a free one; Zenoh then advertises
the port it actually got) and connects to ``P``, retrying until someone holds it, so the start
order does not matter. The holder of ``P`` gossips the peers' own locators, so every pair ends
up directly connected: that matters because peers in Zenoh's default ``peer_to_peer`` routing
do not forward for others. If the holder exits, the others stay connected to each other and
their connectors retry ``P``; the next process to start binds ``P`` and they all reconnect to
it, so processes started later still find the group. The holder's connector to ``P`` reaches
itself and is refused by Zenoh (``CONNECTION_TO_SELF``, retried once a second, harmless; it
also makes the holder's ``zenoh.open`` wait the scouting delay, about 0.5 s).

Why not let Zenoh retry the rendezvous listen in the background (``listen/timeout_ms``)? In
Zenoh 1.10 that retry loop ignores session close, which then hangs 10 s and fails.

Verified with real OS processes in ``tests/test_bus_session.py``.

Router (docker-compose): pure configuration
-------------------------------------------
``configs/zenoh/client.json5`` puts a process in client mode against the router
``tcp/zenoh:7447``; ``configs/zenoh/router.json5`` configures ``zenohd``. TLS or access control
are likewise edits of those files.

Sources, highest priority first
-------------------------------
1. the arguments of :func:`session_config`;
2. environment: ``PDMP_ZENOH_MODE`` (``peer`` | ``client``), ``PDMP_ZENOH_CONNECT`` and
   ``PDMP_ZENOH_LISTEN`` (comma-separated endpoints, replacing the lists), ``PDMP_ZENOH_CONFIG``
   (a JSON5 file), ``PDMP_ZENOH_PEER_PORT`` (the rendezvous port of the built-in default);
3. the file, if any (taken as is);
4. the built-in default above (identical to ``configs/zenoh/peer.json5``).
"""

from __future__ import annotations

import json
import os
import re
import socket
from collections.abc import Mapping, MutableMapping, Sequence
from pathlib import Path
from typing import Any, Final

import zenoh

ENV_CONFIG: Final = "PDMP_ZENOH_CONFIG"
ENV_MODE: Final = "PDMP_ZENOH_MODE"
ENV_CONNECT: Final = "PDMP_ZENOH_CONNECT"
ENV_LISTEN: Final = "PDMP_ZENOH_LISTEN"
ENV_PEER_PORT: Final = "PDMP_ZENOH_PEER_PORT"

MODES: Final = ("peer", "client")
DEFAULT_PEER_PORT: Final = 7448
"""Loopback rendezvous port of the router-less default (7447 is left to a ``zenohd``)."""
LOCAL_ROUTER_ENDPOINT: Final = "tcp/127.0.0.1:7447"
"""Router a client connects to when no endpoint is given."""

CLIENT_CONNECT_TIMEOUT_MS: Final = 10000
"""How long a client waits for its router at start-up before failing."""
RETRY: Final = {"period_init_ms": 250, "period_max_ms": 1000, "period_increase_factor": 2}
"""Connect retry: first after 0.25 s, then doubling up to once a second."""

_ENDPOINT_PATTERN: Final = re.compile(r"^[a-z][a-z0-9-]*/\S+$")

ENV_RUNTIME: Final = "ZENOH_RUNTIME"
"""Zenoh's own variable for the threads of its runtimes (read once, at its first session)."""
COMPACT_RUNTIME: Final = ("(rx: (handover: app), tx: (handover: app), net: (handover: app), "
                          "acc: (handover: app))")
"""Every task of Zenoh's receive, transmit, network and accept runtimes on its one
application thread (see :func:`use_compact_runtime`)."""


def use_compact_runtime(environ: MutableMapping[str, str] | None = None) -> str:
    """Give Zenoh one thread for all its tasks in this process, unless ``ZENOH_RUNTIME`` is set.

    A node with a few links that answers each input at a steady rate (an agent at 100 Hz)
    spends most of its transport CPU on waking threads: by default Zenoh receives on one
    thread, hands the sample to another and transmits on a third, and on a loaded machine each
    wake-up costs tens of microseconds. :data:`COMPACT_RUNTIME` hands Zenoh's receive,
    transmit, network and accept runtimes over to its application runtime (one worker thread),
    so fewer threads wake per message. ``bench/soak.py --control K`` measures the agents'
    CPU per cycle with it beside K agents on Zenoh's defaults, in one run.

    Zenoh reads the variable once, when the process opens its first session: call this before
    that. A value already in ``environ`` (a user's own tuning) is kept.

    Parameters
    ----------
    environ : mutable mapping, optional
        The environment to set (default ``os.environ``).

    Returns
    -------
    str
        The value in effect.
    """
    environ = os.environ if environ is None else environ
    return environ.setdefault(ENV_RUNTIME, COMPACT_RUNTIME)


def free_loopback_port() -> int:
    """A TCP port of 127.0.0.1 that is free right now (bind to port 0, read it, close).

    Another process may take it before it is used; good enough to isolate tests and runs
    (each with its own rendezvous port).
    """
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def rendezvous_endpoints(port: int = DEFAULT_PEER_PORT) -> tuple[list[str], list[str]]:
    """Listen and connect endpoints of the router-less loopback peer set-up.

    Parameters
    ----------
    port : int
        The rendezvous TCP port on 127.0.0.1, 1..65535.

    Returns
    -------
    listen : list of str
        The rendezvous port (bound by whoever gets it first; failing is not an error) and a
        free port of this process's own.
    connect : list of str
        The rendezvous port.
    """
    if isinstance(port, bool) or not isinstance(port, int) or not 1 <= port <= 65535:
        raise ValueError(f"peer port: must be an int in 1..65535, got {port!r}")
    rendezvous = f"tcp/127.0.0.1:{port}"
    listen = [f"{rendezvous}#exit_on_failure=false", "tcp/127.0.0.1:0"]
    return listen, [rendezvous]


def default_config_dict(mode: str = "peer", peer_port: int = DEFAULT_PEER_PORT) -> dict[str, Any]:
    """The built-in configuration as plain data (``configs/zenoh/peer.json5`` for peers).

    Parameters
    ----------
    mode : str
        ``"peer"`` (router-less loopback set-up) or ``"client"`` (router at
        :data:`LOCAL_ROUTER_ENDPOINT`).
    peer_port : int
        Rendezvous port for peers.

    Returns
    -------
    dict
        A Zenoh configuration tree.
    """
    _check_mode(mode, "mode")
    scouting = {"multicast": {"enabled": False}, "gossip": {"enabled": True, "multihop": False}}
    if mode == "client":
        return {
            "mode": "client",
            "connect": {
                "endpoints": [LOCAL_ROUTER_ENDPOINT],
                "timeout_ms": CLIENT_CONNECT_TIMEOUT_MS,
                "retry": dict(RETRY),
            },
            "scouting": scouting,
        }
    listen, connect = rendezvous_endpoints(peer_port)
    return {
        "mode": "peer",
        "connect": {"endpoints": connect, "retry": dict(RETRY)},
        "listen": {"endpoints": listen},
        "scouting": scouting,
    }


def parse_endpoints(value: str | Sequence[str], source: str) -> list[str]:
    """Endpoints from a comma-separated string or a sequence of strings.

    Parameters
    ----------
    value : str or sequence of str
        E.g. ``"tcp/127.0.0.1:7447,tcp/127.0.0.1:7448"``.
    source : str
        Where the value came from, for error messages (an argument or an env var name).

    Returns
    -------
    list of str
        The endpoints, stripped.

    Raises
    ------
    ValueError
        If the list is empty or an endpoint is not ``<protocol>/<address>``.
    """
    items = value.split(",") if isinstance(value, str) else list(value)
    endpoints = []
    for item in items:
        if not isinstance(item, str):
            raise ValueError(f"{source}: endpoint: must be a str, got {type(item).__name__}")
        endpoint = item.strip()
        if not _ENDPOINT_PATTERN.match(endpoint):
            raise ValueError(
                f"{source}: endpoint: must look like <protocol>/<address> "
                f"(e.g. tcp/127.0.0.1:7447), got {item!r}"
            )
        endpoints.append(endpoint)
    if not endpoints:
        raise ValueError(f"{source}: no endpoint given")
    return endpoints


def _check_mode(mode: Any, source: str) -> str:
    if mode not in MODES:
        raise ValueError(f"{source}: unknown Zenoh mode {mode!r}; use one of {list(MODES)}")
    return mode


def _insert(config: zenoh.Config, key: str, value: Any, source: str) -> None:
    try:
        config.insert_json5(key, json.dumps(value))
    except zenoh.ZError as error:
        raise ValueError(f"{source}: Zenoh rejected {key} = {value!r}: {error}") from None


def _load_file(path: str | Path, source: str) -> zenoh.Config:
    file = Path(path)
    if not file.is_file():
        raise ValueError(f"{source}: Zenoh config file {str(file)!r} does not exist")
    try:
        return zenoh.Config.from_file(str(file))
    except zenoh.ZError as error:
        raise ValueError(f"{source}: cannot load Zenoh config {str(file)!r}: {error}") from None


def _file_mode(config: zenoh.Config) -> str | None:
    return json.loads(config.get_json("mode"))


def session_config(
    path: str | Path | None = None,
    mode: str | None = None,
    connect: str | Sequence[str] | None = None,
    listen: str | Sequence[str] | None = None,
    *,
    peer_port: int | None = None,
    environ: Mapping[str, str] | None = None,
) -> zenoh.Config:
    """Build the Zenoh configuration of a process (see the module docstring for the rules).

    Parameters
    ----------
    path : str or Path, optional
        JSON5 Zenoh configuration file; default: env ``PDMP_ZENOH_CONFIG``, else built in.
    mode : str, optional
        ``"peer"`` or ``"client"``; default: env ``PDMP_ZENOH_MODE``, else the file's, else peer.
    connect : str or sequence of str, optional
        Endpoints to connect to (replace the file's or default list); default: env
        ``PDMP_ZENOH_CONNECT``.
    listen : str or sequence of str, optional
        Endpoints to listen on (replace the list); default: env ``PDMP_ZENOH_LISTEN``.
    peer_port : int, optional
        Rendezvous port of the built-in peer set-up; default: env ``PDMP_ZENOH_PEER_PORT``,
        else :data:`DEFAULT_PEER_PORT`. Ignored when a file is used.
    environ : mapping, optional
        Environment to read (default ``os.environ``); tests pass their own.

    Returns
    -------
    zenoh.Config
        Ready for ``zenoh.open`` (or :class:`bus.node.Bus`).

    Raises
    ------
    ValueError
        Unknown mode, missing or invalid file, malformed endpoint or port, or a client
        configuration without any router endpoint.
    """
    env = os.environ if environ is None else environ

    path_source = "path argument"
    if path is None and env.get(ENV_CONFIG):
        path, path_source = env[ENV_CONFIG], ENV_CONFIG
    config = _load_file(path, path_source) if path is not None else None

    if mode is not None:
        mode = _check_mode(mode, "mode argument")
    elif env.get(ENV_MODE):
        mode = _check_mode(env[ENV_MODE].strip(), ENV_MODE)
    elif config is not None and _file_mode(config) is not None:
        mode = _check_mode(_file_mode(config), f"{path_source} {str(path)!r}")
    else:
        mode = "peer"

    if config is None:
        if peer_port is None and env.get(ENV_PEER_PORT):
            text = env[ENV_PEER_PORT].strip()
            if not text.isdigit():
                raise ValueError(f"{ENV_PEER_PORT}: must be an integer port, got {text!r}")
            peer_port = int(text)
        tree = default_config_dict(mode, DEFAULT_PEER_PORT if peer_port is None else peer_port)
        config = zenoh.Config.from_json5(json.dumps(tree))
    else:
        _insert(config, "mode", mode, "mode")

    if connect is not None:
        _insert(
            config,
            "connect/endpoints",
            parse_endpoints(connect, "connect argument"),
            "connect argument",
        )
    elif env.get(ENV_CONNECT):
        _insert(
            config, "connect/endpoints", parse_endpoints(env[ENV_CONNECT], ENV_CONNECT), ENV_CONNECT
        )
    if listen is not None:
        _insert(
            config,
            "listen/endpoints",
            parse_endpoints(listen, "listen argument"),
            "listen argument",
        )
    elif env.get(ENV_LISTEN):
        _insert(
            config, "listen/endpoints", parse_endpoints(env[ENV_LISTEN], ENV_LISTEN), ENV_LISTEN
        )

    if mode == "client" and not _endpoints(config, "connect/endpoints", "client"):
        raise ValueError(
            "client mode needs a router endpoint: give connect=..., PDMP_ZENOH_CONNECT or a "
            "config file with connect/endpoints (e.g. configs/zenoh/client.json5)"
        )
    return config


def _endpoints(config: zenoh.Config, key: str, mode: str) -> list[str]:
    """The endpoint list of ``key`` for ``mode`` (lists may be given per mode in Zenoh)."""
    value = json.loads(config.get_json(key))
    if isinstance(value, dict):
        value = value.get(mode) or []
    return list(value or [])


def describe(config: zenoh.Config) -> dict[str, Any]:
    """Mode, endpoints and multicast flag of a configuration, for logs and tests.

    Returns
    -------
    dict
        ``{"mode": str, "connect": list, "listen": list, "multicast": bool | None}``.
    """
    mode = json.loads(config.get_json("mode")) or "peer"
    return {
        "mode": mode,
        "connect": _endpoints(config, "connect/endpoints", mode),
        "listen": _endpoints(config, "listen/endpoints", mode),
        "multicast": json.loads(config.get_json("scouting/multicast/enabled")),
    }
