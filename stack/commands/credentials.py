"""``pdmp credentials STACK --out DIR [--tls|--no-tls] [--hosts HOST=ADDR,...] [--days N]``.

Makes the credentials of a stack placed on several hosts (:meth:`bus.security.RunCredentials.
make_for_stack`): one user per process, ``launcher`` and ``router-<host>`` per router, with
random passwords (``users.txt``, the routers' dictionary), a client configuration per process
and for the launcher (``<user>.json5``: every router's endpoint) and, for a ``tls`` stack, a
certificate authority of this run with one certificate and key per user (``tls/``; a router's
certificate names its host's address, and ``--hosts`` adds addresses). Every file mode 0600 in
0700 folders. Each host's share is written too, ``hosts/<host>/`` (:meth:`bus.security.
RunCredentials.write_host_subsets`): the credentials of the processes placed on it and
``launcher``, its router's if it runs one (then with every user's password: the router's
dictionary), the CA's certificate; copy to each host only its share (same path or not:
``pdmp up --credentials`` and ``pdmp router --credentials`` rewrite the client files for where
it is). JSON: ``credentials``, ``users``, ``routers``, ``tls``, ``files``, ``hosts`` (host ->
its share's ``folder``, ``users`` and ``passwords``, how many passwords it holds).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

NAME = "credentials"
HELP = ("make per-run users, passwords and (TLS) certificates for a stack placed on several "
        "hosts, and each host's share (DIR/hosts/HOST)")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("stack", metavar="STACK", help="stack name or path of a stack file "
                        "with [hosts] and [routers]")
    parser.add_argument("--out", type=Path, required=True, metavar="DIR",
                        help="folder to write (made mode 0700)")
    tls = parser.add_mutually_exclusive_group()
    tls.add_argument("--tls", dest="tls", action="store_true", default=None,
                     help="make the CA and certificates (default for [routers] protocol tls)")
    tls.add_argument("--no-tls", dest="tls", action="store_false",
                     help="user/password only (a [routers] protocol tcp stack)")
    parser.add_argument("--hosts", default=None, metavar="HOST=ADDR,...",
                        help="more addresses or DNS names a router host's certificate names")
    parser.add_argument("--days", type=int, default=30, help="certificate validity (default 30)")


def parse_hosts(value: str | None) -> dict[str, list[str]]:
    """``hub=10.0.0.1,hub=hub.lan`` -> ``{"hub": ["10.0.0.1", "hub.lan"]}``."""
    extra: dict[str, list[str]] = {}
    for item in (value or "").split(","):
        if not item.strip():
            continue
        host, equals, address = item.strip().partition("=")
        if not equals or not host or not address:
            raise ValueError(f"--hosts: expected HOST=ADDRESS items, got {item!r}")
        extra.setdefault(host, []).append(address)
    return extra


def run(args: argparse.Namespace) -> dict[str, Any]:
    from bus.security import HOSTS_DIR, RunCredentials
    from bus.stackfile import load_stack

    stack = load_stack(args.stack)
    extra = parse_hosts(args.hosts)
    routers = [] if stack.routers is None else list(stack.routers.hosts)
    for host in extra:
        if host not in routers:
            raise ValueError(f"--hosts: {host!r} runs no router of the stack ({routers})")
    credentials = RunCredentials.make_for_stack(stack, args.out, args.tls, extra, args.days)
    files = sorted(str(path.relative_to(credentials.directory))
                   for path in credentials.directory.rglob("*") if path.is_file())
    hosts = {}
    for host in stack.hosts:
        share = RunCredentials.load(credentials.directory / HOSTS_DIR / host)
        hosts[host] = {"folder": str(share.directory), "users": list(share.own_users),
                       "passwords": len(share.passwords)}
    return {"credentials": str(credentials.directory), "stack": stack.name,
            "users": sorted(credentials.passwords), "routers": dict(credentials.routers),
            "tls": credentials.tls is not None, "files": files, "hosts": hosts}
