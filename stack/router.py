"""``pdmp router``: a Zenoh router in router mode, run by the eclipse-zenoh Python package.

Two ways to configure it:

- ``--config FILE``: a configuration in ``zenohd``'s JSON5 format (the same file runs under
  ``zenohd -c FILE``), checked before the router opens: ``mode`` must be ``router``, at least
  one ``listen/endpoints`` entry given by the file (a file without ``listen`` is refused:
  Zenoh's default, which ``zenohd`` would use, listens on every interface, ``tcp/[::]:7447``;
  write that endpoint if it is meant), every file named under ``transport/link/tls`` and
  ``transport/auth/usrpwd/dictionary_file`` must exist, a TLS listener needs
  ``listen_certificate`` and ``listen_private_key``, and an enabled ``access_control`` needs
  ``rules``, ``subjects`` and ``policies`` whose ids agree. A bad file exits 2 naming the field
  (Zenoh's own parse errors with the file's line and column).
- ``--stack F --credentials DIR [--host NAME] [--listen ENDPOINT ...]``: the router of ``NAME``
  in a stack placed on several hosts (:mod:`bus.stackfile` ``[routers]``), with the run's
  user/password dictionary, mutual TLS with the run's certificates and the stack's access
  control (:func:`bus.security.host_router_config_dict`). ``--host`` defaults to the stack's only
  router, or the one whose address ``--listen`` names; ``--listen`` defaults to the stack's
  endpoint for it. ``--print-config`` prints the configuration instead of running it (a file
  ``zenohd`` reads).

It runs until SIGTERM or SIGINT, then closes the session (its links, its listeners) and prints
its report: ``router`` (the Zenoh id), ``listen``, ``connect``, ``access_control``, ``tls``,
``stopped_by`` and ``uptime_s``. When it is listening it writes
``pdmp router: listening on ...`` to standard error.
"""

from __future__ import annotations

import argparse
import json
import re
import signal
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Final

NAME: Final = "router"
HELP: Final = ("run a Zenoh router (zenohd's JSON5 config, or made from a stack file with its "
               "credentials and access control)")

_SOURCE_PATH: Final = re.compile(r"\s+at /\S+(\.rs:\d+)\.?")
_JSON_ERROR: Final = re.compile(r'msg: "(?P<msg>.*)", location: Some\(Location \{ line: '
                                r'(?P<line>\d+), column: (?P<column>\d+) \}\)')
_TLS_FILES: Final = ("root_ca_certificate", "listen_certificate", "listen_private_key",
                     "connect_certificate", "connect_private_key")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", type=Path, default=None, metavar="FILE",
                        help="Zenoh router configuration (zenohd's JSON5 format)")
    parser.add_argument("--stack", default=None, metavar="STACK",
                        help="make the configuration from this stack file's [routers] and "
                             "access control (with --credentials)")
    parser.add_argument("--credentials", type=Path, default=None, metavar="DIR",
                        help="the folder made by pdmp credentials (with --stack)")
    parser.add_argument("--host", default=None, metavar="NAME",
                        help="which [routers] host this is (default: the only one, or the one "
                             "whose address --listen names)")
    parser.add_argument("--listen", action="append", default=None, metavar="ENDPOINT",
                        help="endpoint to listen on, e.g. tls/10.231.0.1:7447 (repeatable; "
                             "default: the stack's endpoint for --host)")
    parser.add_argument("--print-config", action="store_true",
                        help="print the configuration (JSON) and exit instead of running")


def clean_error(error: BaseException, source: str) -> str:
    """Zenoh's error text without Rust source paths; parse errors as ``FILE:LINE:COL: msg``."""
    text = _SOURCE_PATH.sub("", str(error)).strip()
    match = _JSON_ERROR.search(text)
    if match:
        message = match.group("msg").replace('\\"', '"')
        return f"{source}:{match.group('line')}:{match.group('column')}: {message}"
    return f"{source}: {text}"


def _get(config: Any, key: str) -> Any:
    return json.loads(config.get_json(key))


def _mode_list(value: Any) -> list[Any]:
    """A Zenoh list that may be given per mode (``{router: [...], peer: [...]}``)."""
    if isinstance(value, dict):
        value = value.get("router")
    return list(value or [])


def check_router_config(config: Any, source: str) -> dict[str, Any]:
    """Check a loaded router configuration before it opens (see the module docstring).

    Returns
    -------
    dict
        ``listen``, ``connect``, ``access_control`` (bool) and ``tls`` (bool) for the report.

    Raises
    ------
    ValueError
        Naming ``source`` and the field.
    """
    import zenoh

    mode = _get(config, "mode")
    if mode != "router":
        raise ValueError(f"{source}: mode: must be \"router\" for pdmp router, got {mode!r}")
    endpoints = _get(config, "listen/endpoints")
    if endpoints == _get(zenoh.Config(), "listen/endpoints"):
        default = ", ".join(str(item) for item in _mode_list(endpoints))
        raise ValueError(f"{source}: listen/endpoints: missing (Zenoh's default listens on every "
                         f"interface, {default}); name the endpoint(s), e.g. "
                         "[\"tls/ADDRESS:7447\"]")
    listen = [str(item) for item in _mode_list(endpoints)]
    if not listen:
        raise ValueError(f"{source}: listen/endpoints: no endpoint to listen on")
    connect = [str(item) for item in _mode_list(_get(config, "connect/endpoints"))]
    tls = _get(config, "transport/link/tls") or {}
    for field in _TLS_FILES:
        value = tls.get(field)
        if value is not None and not Path(value).is_file():
            raise ValueError(f"{source}: transport/link/tls/{field}: no such file {value!r}")
    uses_tls = any(endpoint.startswith("tls/") for endpoint in listen + connect)
    if any(endpoint.startswith("tls/") for endpoint in listen):
        for field in ("listen_certificate", "listen_private_key"):
            if not tls.get(field):
                raise ValueError(f"{source}: transport/link/tls/{field}: a tls/ listener "
                                 "needs it")
    if tls.get("enable_mtls") and not tls.get("root_ca_certificate"):
        raise ValueError(f"{source}: transport/link/tls/root_ca_certificate: enable_mtls needs "
                         "the CA that signs the clients' certificates")
    usrpwd = _get(config, "transport/auth/usrpwd") or {}
    dictionary = usrpwd.get("dictionary_file")
    if dictionary is not None and not Path(dictionary).is_file():
        raise ValueError(f"{source}: transport/auth/usrpwd/dictionary_file: no such file "
                         f"{dictionary!r}")
    acl = _get(config, "access_control") or {}
    enabled = bool(acl.get("enabled"))
    if enabled:
        for field in ("rules", "subjects", "policies"):
            if not acl.get(field):
                raise ValueError(f"{source}: access_control/{field}: missing or empty (an "
                                 "enabled access control needs rules, subjects and policies)")
        rules = [rule.get("id") for rule in acl["rules"]]
        subjects = [subject.get("id") for subject in acl["subjects"]]
        for field, ids in (("rules", rules), ("subjects", subjects)):
            for index, item in enumerate(ids):
                if ids.count(item) > 1:
                    raise ValueError(f"{source}: access_control/{field}[{index}]/id: duplicate "
                                     f"{item!r}")
        for index, policy in enumerate(acl["policies"]):
            for field, known in (("rules", rules), ("subjects", subjects)):
                for item in policy.get(field) or []:
                    if item not in known:
                        raise ValueError(f"{source}: access_control/policies[{index}]/{field}: "
                                         f"unknown id {item!r}")
    return {"listen": listen, "connect": connect, "access_control": enabled, "tls": uses_tls}


def config_from_tree(tree: Any, source: str) -> Any:
    """A router configuration from a JSON-like tree, loaded by Zenoh itself.

    Raises
    ------
    ValueError
        A tree that is not JSON or that Zenoh refuses, naming ``source``.
    """
    import zenoh

    try:
        text = json.dumps(tree, allow_nan=False)
    except (TypeError, ValueError) as error:
        raise ValueError(f"{source}: not a JSON configuration ({error})") from None
    try:
        return zenoh.Config.from_json5(text)
    except zenoh.ZError as error:
        raise ValueError(clean_error(error, source)) from None


def load_config_file(path: Path) -> Any:
    """A ``zenohd`` JSON5 configuration file, loaded by Zenoh itself.

    Raises
    ------
    ValueError
        A missing file or one Zenoh refuses (line and column).
    """
    import zenoh

    if not path.is_file():
        raise ValueError(f"--config: no such file {path}")
    try:
        return zenoh.Config.from_file(str(path))
    except zenoh.ZError as error:
        raise ValueError(clean_error(error, str(path))) from None


def _router_host(stack: Any, host: str | None, listen: Sequence[str] | None) -> str:
    routers = list(stack.routers.hosts)
    if host is not None:
        return host
    if len(routers) == 1:
        return routers[0]
    for name in routers:
        if listen and any(f"/{stack.hosts[name]}:" in endpoint or
                          f"/[{stack.hosts[name]}]:" in endpoint for endpoint in listen):
            return name
    raise ValueError(f"--host: stack {stack.name!r} has two routers {routers}; say which this "
                     "is")


def stack_router_config(stack_name: str, credentials_dir: Path, host: str | None,
                        listen: Sequence[str] | None) -> tuple[dict[str, Any], str]:
    """The router configuration of a stack on several hosts, and its host name."""
    from bus.security import RunCredentials, host_router_config_dict
    from bus.session import parse_endpoints
    from bus.stackfile import load_stack

    stack = load_stack(stack_name)
    if not stack.multihost or stack.routers is None:
        raise ValueError(f"--stack: {stack.name!r} declares no [hosts] and [routers] (its "
                         "launcher opens its own loopback router)")
    if listen is not None:
        listen = parse_endpoints(listen, "--listen")
    host = _router_host(stack, host, listen)
    credentials = RunCredentials.load(credentials_dir)
    return host_router_config_dict(stack, credentials, host, listen), host


def run_router(config: Any, source: str, stop: threading.Event | None = None) -> dict[str, Any]:
    """Open the router, wait for SIGTERM/SIGINT (or ``stop``), close it; the report."""
    import zenoh

    checked = check_router_config(config, source)
    stop = stop if stop is not None else threading.Event()
    stopped_by: list[str] = []

    def on_signal(signum: int, _frame: object) -> None:
        stopped_by.append(signal.Signals(signum).name)
        stop.set()

    previous = {}
    if threading.current_thread() is threading.main_thread():
        for signum in (signal.SIGTERM, signal.SIGINT):
            previous[signum] = signal.signal(signum, on_signal)
    try:
        try:
            session = zenoh.open(config)
        except zenoh.ZError as error:
            raise ValueError(clean_error(error, source)) from None
        start = time.monotonic()
        zid = str(session.info.zid())
        print(f"pdmp router: listening on {', '.join(checked['listen'])} (router {zid}; "
              f"access control {'on' if checked['access_control'] else 'OFF'}, "
              f"tls {'on' if checked['tls'] else 'off'})", file=sys.stderr, flush=True)
        try:
            while not stop.wait(0.2):
                pass
        finally:
            session.close()
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
    return {"router": zid, **checked, "stopped_by": stopped_by[0] if stopped_by else "stop",
            "uptime_s": time.monotonic() - start}


def run(args: argparse.Namespace) -> dict[str, Any]:
    if (args.config is None) == (args.stack is None):
        raise ValueError("give either --config FILE or --stack STACK --credentials DIR")
    if args.config is not None:
        if args.credentials is not None or args.host is not None or args.listen is not None:
            raise ValueError("--config: the file says everything; --credentials, --host and "
                             "--listen go with --stack")
        config, source = load_config_file(args.config), str(args.config)
        tree = None
    else:
        if args.credentials is None:
            raise ValueError("--stack: needs --credentials DIR (made by pdmp credentials)")
        tree, host = stack_router_config(args.stack, args.credentials, args.host, args.listen)
        source = f"router of host {host!r} of {args.stack}"
        config = config_from_tree(tree, source)
    if args.print_config:
        if tree is None:
            tree = {key: _get(config, key) for key in ("mode", "listen", "connect",
                                                       "transport", "access_control")}
        print(json.dumps(tree, indent=2))
        check_router_config(config, source)
        return {"printed": True}
    return run_router(config, source)
