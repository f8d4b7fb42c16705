"""Who may say what: per-run credentials and Zenoh access control made from a stack file.

A secured run (the default of ``pdmp up``) has one Zenoh router, opened inside the launcher on a
loopback port, that every process reaches in client mode; no process listens itself, so nothing
can join the run beside the router. The router

- authenticates every session by user name and password (Zenoh's ``usrpwd``): one user per
  process of the stack file (its ``id``) plus ``launcher``, with passwords made for this run
  only (:class:`RunCredentials`), kept in files only their owner may read;
- enforces Zenoh's access control with ``default_permission = "deny"``: a process may put only
  on the keys its stack-file entry declares as outputs, and receive only its
  declared inputs (:func:`access_control`): the router sends a process only the data of its
  inputs, whatever it subscribes to. The launcher may read everything, and publish only
  the outputs of processes it stands in for (``pdmp replay``, tests that start a subset).

So the mission status the launcher believes can only come from the planner, the physics report
only from the sim, a trajectory only from the planner and a robot's commands only from its
agent; a forged put by any other session is dropped by the router, and a peer without the run's
credentials cannot open a session at all.

Several hosts (a stack file with ``[hosts]`` and ``[routers]``, :mod:`bus.stackfile`):
:meth:`RunCredentials.make_for_stack` (``pdmp credentials``) makes the same user/password
dictionary plus, with TLS, a certificate authority of the run and one certificate per user
(``CN`` = the user: each process id, ``launcher``, and ``router-<host>`` for each router, whose
certificate also names the host's address). Sessions then use mutual TLS (``enable_mtls``: the
router accepts only certificates of the run's CA, a client only a router certificate of the run
that names the address it dialled) *and* user/password, and the access-control subjects require
both the user name and the certificate's common name. Each client lists every router's endpoint;
the routers of a mesh connect to each other as ``router-<host>`` users that may pass everything
of the namespace on (each router holds its own clients to their rules). The CA's private key is
not kept: to add a host, make new credentials.

Each host needs only its share (:meth:`RunCredentials.write_host_subsets`, ``hosts/<host>/``):
the users of the processes placed on it and ``launcher`` (their passwords, client files,
certificates and keys), ``router-<host>`` if it runs a router, and the CA's certificate. Zenoh's
``usrpwd`` checks a connecting session against the accepting router's dictionary, so a router
host's share holds every user's password (``users.txt``: the processes, ``launcher`` and the
other routers of a mesh, which connect to it); any other host's holds only its own users'.
"""

from __future__ import annotations

import contextlib
import datetime
import ipaddress
import json
import os
import secrets
import shutil
import tempfile
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Final

from bus.stackfile import StackSpec

__all__ = ["LAUNCHER_USER", "MissingCredentials", "RunCredentials", "TlsFiles", "access_control",
           "router_config_dict", "host_router_config_dict", "client_config_dict", "router_user"]

LAUNCHER_USER: Final = "launcher"
_ROUTER_USER: Final = "router"
ROUTER_USER_PREFIX: Final = "router-"
MANIFEST: Final = "credentials.json"
MANIFEST_FORMAT: Final = "pdmp-credentials"
HOSTS_DIR: Final = "hosts"
"""Sub-folder of ``pdmp credentials`` with each host's share, ``hosts/<host>/``."""
CERTIFICATE_DAYS: Final = 30
CLIENT_CONNECT_TIMEOUT_MS: Final = 60000
"""How long a client of a multi-host run waits for a router at start-up."""
RETRY: Final = {"period_init_ms": 250, "period_max_ms": 1000, "period_increase_factor": 2}
_ALL_MESSAGES: Final = ("put", "delete", "declare_subscriber", "query", "declare_queryable",
                        "reply", "liveliness_token", "declare_liveliness_subscriber",
                        "liveliness_query")


class MissingCredentials(KeyError, ValueError):
    """A user whose credentials a folder does not hold (a ``ValueError``: the CLI exits 2)."""

    def __str__(self) -> str:
        return str(self.args[0]) if self.args else ""


def router_user(host: str) -> str:
    """The user (and certificate common name) of the router on ``host``."""
    return f"{ROUTER_USER_PREFIX}{host}"


@dataclass(frozen=True)
class TlsFiles:
    """Where a run's TLS files are: ``<directory>/tls/ca.pem``, ``<user>.pem``, ``<user>.key``."""

    directory: Path

    @property
    def ca(self) -> Path:
        return self.directory / "ca.pem"

    def certificate(self, user: str) -> Path:
        return self.directory / f"{user}.pem"

    def key(self, user: str) -> Path:
        return self.directory / f"{user}.key"

    def client_section(self, user: str) -> dict[str, Any]:
        """``transport/link/tls`` of a client or a mesh router that dials out as ``user``."""
        return {"root_ca_certificate": str(self.ca.resolve()),
                "connect_certificate": str(self.certificate(user).resolve()),
                "connect_private_key": str(self.key(user).resolve()),
                "enable_mtls": True, "verify_name_on_connect": True}

    def router_section(self, user: str) -> dict[str, Any]:
        """``transport/link/tls`` of a router (it listens and, in a mesh, dials as ``user``)."""
        return {**self.client_section(user),
                "listen_certificate": str(self.certificate(user).resolve()),
                "listen_private_key": str(self.key(user).resolve())}


@dataclass(frozen=True)
class RunCredentials:
    """User names and passwords of one run, and where their files are.

    Attributes
    ----------
    directory : Path
        Folder of the dictionary file and each user's client configuration (mode 0700).
    passwords : dict of str to str
        User (process id, or ``launcher``) -> password.
    endpoint : str
        The router's endpoint, ``tcp/127.0.0.1:PORT`` (the first router of several hosts).
    endpoints : tuple of str
        Every router's endpoint (several hosts; default: ``endpoint`` alone).
    tls : TlsFiles or None
        The run's certificates (several hosts with ``protocol = "tls"``).
    routers : dict of str to str
        Host -> its router's endpoint (several hosts).
    users : tuple of str
        The users this folder can act as (client file, certificate and key); default: every
        user of ``passwords``. A host's share knows more passwords (a router's dictionary)
        than it has users.
    host : str or None
        The host whose share this folder is (``hosts/<host>/``), None for the whole run.
    """

    directory: Path
    passwords: Mapping[str, str]
    endpoint: str
    endpoints: tuple[str, ...] = ()
    tls: TlsFiles | None = None
    routers: Mapping[str, str] = field(default_factory=dict)
    users: tuple[str, ...] = ()
    host: str | None = None

    @property
    def own_users(self) -> tuple[str, ...]:
        """The users this folder can act as (see ``users``)."""
        return self.users or tuple(self.passwords)

    def require(self, users: Iterable[str], what: str = "") -> None:
        """Raise :class:`MissingCredentials` naming the first of ``users`` this folder lacks
        (and the folder) so a process without credentials stops before it starts."""
        for user in users:
            if user not in self.own_users:
                share = "" if self.host is None else f" (the share of host {self.host!r})"
                raise MissingCredentials(
                    f"--credentials: {self.directory}{share} holds no credentials for user "
                    f"{user!r}{what}; it holds {sorted(self.own_users)}")

    @property
    def connect(self) -> list[str]:
        """The endpoints a client connects to."""
        return list(self.endpoints or (self.endpoint,))

    @classmethod
    def make(cls, users: Iterable[str], directory: str | Path, endpoint: str) -> RunCredentials:
        """Fresh random passwords for ``users`` (and the launcher), written under ``directory``.

        Files: ``users.txt`` (the router's ``user:password`` dictionary) and ``<user>.json5``
        (a client configuration for that user), all mode 0600 in a 0700 folder.
        """
        directory = Path(directory)
        directory.mkdir(parents=True, exist_ok=True)
        os.chmod(directory, 0o700)
        names = [LAUNCHER_USER, *users]
        for name in names:
            if not name or ":" in name or "\n" in name:
                raise ValueError(f"user name {name!r} cannot go into a Zenoh dictionary file")
        passwords = {name: secrets.token_urlsafe(24) for name in dict.fromkeys(names)}
        credentials = cls(directory, passwords, endpoint)
        _write_private(credentials.dictionary_file,
                       "".join(f"{user}:{password}\n" for user, password in passwords.items()))
        for user in passwords:
            _write_private(credentials.client_file(user),
                           json.dumps(client_config_dict(endpoint, user, passwords[user]),
                                      indent=2) + "\n")
        return credentials

    @classmethod
    def make_for_stack(cls, stack: StackSpec, directory: str | Path, tls: bool | None = None,
                       router_addresses: Mapping[str, Sequence[str]] | None = None,
                       days: int = CERTIFICATE_DAYS) -> RunCredentials:
        """Credentials of a stack placed on several hosts (``pdmp credentials``).

        Parameters
        ----------
        stack : StackSpec
            With ``[hosts]`` and ``[routers]``.
        directory : str or Path
            Written: ``users.txt``, ``<user>.json5`` (client configuration of each process and
            of ``launcher``), ``credentials.json`` (what :meth:`load` reads) and, with TLS,
            ``tls/ca.pem`` and ``tls/<user>.pem`` / ``.key`` for every user and router.
        tls : bool, optional
            Make the certificates; default: the stack's ``[routers] protocol`` is ``tls``.
        router_addresses : mapping, optional
            Router host -> more addresses its certificate names (beside the stack's address).
        days : int
            Validity of the certificates.

        Raises
        ------
        ValueError
            A stack without hosts, or TLS asked of a ``tcp`` stack.
        """
        if not stack.multihost or stack.routers is None:
            raise ValueError(f"stack {stack.name!r}: declares no [hosts] and [routers]; a "
                             "single-host run makes its credentials itself (pdmp up)")
        use_tls = stack.routers.protocol == "tls" if tls is None else bool(tls)
        if use_tls != (stack.routers.protocol == "tls"):
            raise ValueError(f"--tls: the stack's [routers] protocol is "
                             f"{stack.routers.protocol!r}; certificates need \"tls\" (and "
                             "\"tls\" needs certificates)")
        if not isinstance(days, int) or isinstance(days, bool) or not 1 <= days <= 3650:
            raise ValueError(f"--days: expected an integer in 1..3650, got {days!r}")
        directory = Path(directory)
        routers = {host: stack.router_endpoint(host) for host in stack.routers.hosts}
        users = [LAUNCHER_USER, *(process.id for process in stack.processes),
                 *(router_user(host) for host in routers)]
        made = cls.make(users[1:], directory, next(iter(routers.values())))
        for host in routers:  # a router is no client: its password stays in users.txt only
            made.client_file(router_user(host)).unlink(missing_ok=True)
        tls_files = TlsFiles(directory / "tls") if use_tls else None
        if tls_files is not None:
            addresses = {router_user(host): [stack.hosts[host], host,
                                             *(router_addresses or {}).get(host, ())]
                         for host in routers}
            _make_certificates(tls_files, users, addresses, days)
        _write_private(directory / MANIFEST, json.dumps({
            "format": MANIFEST_FORMAT, "version": 1, "stack": stack.name,
            "namespace": stack.namespace, "routers": routers, "tls": use_tls,
            "users": users}, indent=2) + "\n")
        made = cls.load(directory)
        made.write_host_subsets(stack)
        return made

    def write_host_subsets(self, stack: StackSpec) -> dict[str, RunCredentials]:
        """Write each host's share under ``<directory>/hosts/<host>/`` (see the module
        docstring): the users of its processes and ``launcher`` if any process is placed there,
        ``router-<host>`` if it runs a router, the CA's certificate (there is no CA key), and
        the dictionary of every user for a router host, else only its own users' passwords.

        Returns
        -------
        dict of str to RunCredentials
            Host -> its share (loaded: the client files name the share's own TLS files).
        """
        if self.host is not None or stack.routers is None:
            raise ValueError(f"{self.directory}: host shares are made from the whole run's "
                             "credentials of a stack with [hosts] and [routers]")
        root = self.directory / HOSTS_DIR
        root.mkdir(exist_ok=True)
        os.chmod(root, 0o700)
        manifest = json.loads((self.directory / MANIFEST).read_text())
        shares: dict[str, RunCredentials] = {}
        for host in stack.hosts:
            placed = [process.id for process in stack.processes_on(host)]
            users = [*([LAUNCHER_USER] if placed else []), *placed,
                     *([router_user(host)] if host in stack.routers.hosts else [])]
            self.require(users, f" (wanted by host {host!r})")
            known = list(self.passwords) if host in stack.routers.hosts else users
            folder = root / host
            if folder.exists():
                shutil.rmtree(folder)
            folder.mkdir()
            os.chmod(folder, 0o700)
            _write_private(folder / "users.txt", "".join(
                f"{user}:{self.passwords[user]}\n" for user in known))
            if self.tls is not None:
                tls = TlsFiles(folder / "tls")
                tls.directory.mkdir()
                os.chmod(tls.directory, 0o700)
                _write_private(tls.ca, self.tls.ca.read_text())
                for user in users:
                    _write_private(tls.certificate(user), self.tls.certificate(user).read_text())
                    _write_private(tls.key(user), self.tls.key(user).read_text())
            _write_private(folder / MANIFEST, json.dumps(
                {**manifest, "host": host, "users": users}, indent=2) + "\n")
            shares[host] = type(self).load(folder)
        return shares

    @classmethod
    def load_for_host(cls, directory: str | Path, stack: StackSpec, host: str
                      ) -> RunCredentials:
        """:meth:`load` the whole run's folder or ``host``'s share, checked for what the
        processes placed on ``host`` and its ``launcher`` need.

        Raises
        ------
        ValueError
            The share of another host, or (:class:`MissingCredentials`) a user the folder holds
            no credentials for, naming the user and the folder.
        """
        placed = [process.id for process in stack.processes_on(host)]  # raises naming hosts
        loaded = cls.load(directory)
        if loaded.host is not None and loaded.host != host:
            raise ValueError(f"--credentials: {directory} is the share of host "
                             f"{loaded.host!r}, not of --host {host!r}")
        loaded.require([LAUNCHER_USER, *placed], f" (needed on host {host!r})")
        return loaded

    @classmethod
    def load(cls, directory: str | Path) -> RunCredentials:
        """Read credentials made by :meth:`make_for_stack` (copied to this host), and write the
        client configurations again for where the folder is now.

        Raises
        ------
        ValueError
            A missing or malformed file, named.
        """
        directory = Path(directory)
        manifest_file = directory / MANIFEST
        if not manifest_file.is_file():
            raise ValueError(f"--credentials: {directory} has no {MANIFEST} (make it with "
                             "pdmp credentials STACK --out DIR)")
        try:
            manifest = json.loads(manifest_file.read_text())
        except (OSError, ValueError) as error:
            raise ValueError(f"{manifest_file}: not readable JSON ({error})") from None
        if not isinstance(manifest, dict) or manifest.get("format") != MANIFEST_FORMAT:
            raise ValueError(f"{manifest_file}: format: expected {MANIFEST_FORMAT!r}")
        routers = manifest.get("routers")
        if (not isinstance(routers, dict) or not routers
                or not all(isinstance(v, str) for v in routers.values())):
            raise ValueError(f"{manifest_file}: routers: expected host -> endpoint")
        passwords: dict[str, str] = {}
        dictionary = directory / "users.txt"
        try:
            lines = dictionary.read_text().splitlines()
        except OSError as error:
            raise ValueError(f"--credentials: cannot read {dictionary}: {error}") from None
        for number, line in enumerate(lines, 1):
            user, colon, password = line.partition(":")
            if not colon or not user or not password:
                raise ValueError(f"{dictionary}: line {number}: expected user:password")
            passwords[user] = password
        users = manifest.get("users", [])
        host = manifest.get("host")
        if (not isinstance(users, list) or not all(isinstance(u, str) for u in users)
                or not (host is None or isinstance(host, str))):
            raise ValueError(f"{manifest_file}: users: expected a list of names (host: a name)")
        for user in users:
            if user not in passwords:
                raise ValueError(f"{dictionary}: no password for {user!r}")
        own = tuple(users) or tuple(passwords)
        tls = TlsFiles(directory / "tls") if manifest.get("tls") else None
        if tls is not None:
            for path in [tls.ca, *(p for user in own
                                   for p in (tls.certificate(user), tls.key(user)))]:
                if not path.is_file():
                    raise ValueError(f"--credentials: missing TLS file {path}")
        endpoints = tuple(routers.values())
        credentials = cls(directory, passwords, endpoints[0], endpoints, tls, dict(routers),
                          own, host)
        for user in own:
            if not user.startswith(ROUTER_USER_PREFIX):
                _write_private(credentials.client_file(user), json.dumps(
                    credentials.client_config(user), indent=2) + "\n")
        return credentials

    def client_config(self, user: str) -> dict[str, Any]:
        """The client configuration of ``user`` against this run's router(s)."""
        return client_config_dict(self.connect, user, self.passwords[user], tls=self.tls,
                                  multihost=bool(self.routers))

    @property
    def dictionary_file(self) -> Path:
        """The router's ``usrpwd`` dictionary."""
        return self.directory / "users.txt"

    def client_file(self, user: str) -> Path:
        """The client configuration file of ``user`` (``PDMP_ZENOH_CONFIG`` of its process).

        Raises
        ------
        MissingCredentials
            A user this folder holds no credentials for (a ``KeyError`` and a ``ValueError``),
            naming the user and the folder.
        """
        self.require([user])
        return self.directory / f"{user}.json5"


def _write_private(path: Path, text: str) -> None:
    """Write ``text`` to ``path``, readable by its owner only, atomically: a temporary sibling
    (``mkstemp`` makes it mode 0600) renamed into place. Every launcher of a several-hosts run
    loads (and so rewrites) the client files of a folder the hosts may share; a truncating
    write let one read an empty file while another wrote it. Unchanged content is not written."""
    with contextlib.suppress(OSError):
        if path.is_file() and not path.is_symlink() and path.read_text() == text:
            os.chmod(path, 0o600)
            return
    descriptor, temporary = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(descriptor, "w") as stream:
            stream.write(text)
            stream.flush()
            os.fsync(stream.fileno())
        os.replace(temporary, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(temporary)
        raise


def access_control(stack: StackSpec, stand_in_for: Sequence[str] = (), *,
                   certificates: bool = False, routers: Sequence[str] = ()) -> dict[str, Any]:
    """The router's ``access_control`` section for ``stack``.

    Parameters
    ----------
    stack : StackSpec
        Each process's ``inputs`` and ``outputs`` become its rules.
    stand_in_for : sequence of str
        Process ids whose outputs the launcher itself publishes (processes it does not start).
    certificates : bool
        Mutual TLS: a subject needs the certificate's common name as well as the user name.
    routers : sequence of str
        Hosts of the other routers of a mesh: their users may pass everything of the namespace.

    Returns
    -------
    dict
        ``{"enabled": True, "default_permission": "deny", "rules", "subjects", "policies"}``
        in Zenoh 1.x's format.
    """
    rules: list[dict[str, Any]] = []
    subjects: list[dict[str, Any]] = []
    policies: list[dict[str, Any]] = []

    # Every session may learn who subscribes to what (egress declare_subscriber): a publisher
    # sends only where a subscriber is known, and a wildcard subscription (the sim's
    # robot/*/command) is wider than the one key an agent may write, so it must pass. That is
    # metadata; the data itself is held to the put rules below.
    rules.append({"id": "learn-subscribers", "permission": "allow", "flows": ["egress"],
                  "messages": ["declare_subscriber"], "key_exprs": [f"{stack.namespace}/**"]})
    rules.append({"id": "subscribe", "permission": "allow", "flows": ["ingress"],
                  "messages": ["declare_subscriber"], "key_exprs": [f"{stack.namespace}/**"]})

    def grant(user: str, inputs: list[str], outputs: list[str]) -> None:
        ids = ["learn-subscribers", "subscribe"]
        if outputs:
            # ingress put: what the user sends (the router drops any other key)
            rules.append({"id": f"{user}-writes", "permission": "allow", "flows": ["ingress"],
                          "messages": ["put"], "key_exprs": outputs})
            ids.append(f"{user}-writes")
        if inputs:
            # the data a user receives is held to its inputs (egress put); what it may declare
            # to subscribe is not: a node reads all its inputs through one subscription, for
            # their arrival order (bus.node.Bus.tap_inputs), and receives only its inputs
            rules.append({"id": f"{user}-receives", "permission": "allow", "flows": ["egress"],
                          "messages": ["put"], "key_exprs": inputs})
            ids.append(f"{user}-receives")
        subject: dict[str, Any] = {"id": user, "usernames": [user]}
        if certificates:
            subject["cert_common_names"] = [user]
        subjects.append(subject)
        policies.append({"rules": ids, "subjects": [user]})

    for process in stack.processes:
        inputs, outputs = stack.declared(process)
        grant(process.id, inputs, outputs)
    stood_in = [key for process in stack.processes if process.id in set(stand_in_for)
                for key in stack.declared(process)[1]]
    grant(LAUNCHER_USER, [f"{stack.namespace}/**"], list(dict.fromkeys(stood_in)))
    if routers:
        # a router of the mesh forwards what its own clients were allowed to say, and what
        # they subscribe to; its own rules held them at its ingress
        rules.append({"id": "mesh", "permission": "allow", "flows": ["ingress", "egress"],
                      "messages": list(_ALL_MESSAGES), "key_exprs": [f"{stack.namespace}/**"]})
        for host in routers:
            subject = {"id": router_user(host), "usernames": [router_user(host)]}
            if certificates:
                subject["cert_common_names"] = [router_user(host)]
            subjects.append(subject)
            policies.append({"rules": ["mesh"], "subjects": [router_user(host)]})
    return {"enabled": True, "default_permission": "deny", "rules": rules,
            "subjects": subjects, "policies": policies}


def router_config_dict(credentials: RunCredentials, acl: Mapping[str, Any]) -> dict[str, Any]:
    """A loopback router that authenticates every session and enforces ``acl``."""
    return {
        "mode": "router",
        "listen": {"endpoints": [credentials.endpoint]},
        "connect": {"endpoints": []},
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
        "transport": {"auth": {"usrpwd": {
            "user": _ROUTER_USER, "password": secrets.token_urlsafe(24),
            "dictionary_file": str(credentials.dictionary_file.resolve())}}},
        "access_control": dict(acl),
    }


def host_router_config_dict(stack: StackSpec, credentials: RunCredentials, host: str,
                            listen: Sequence[str] | None = None) -> dict[str, Any]:
    """The router of ``host`` in a stack placed on several hosts (``pdmp router --stack``).

    It listens on ``listen`` (default: its ``[routers]`` endpoint), connects to the other
    router of a mesh (retrying forever: either may start first or restart), authenticates
    every session by user/password (and mutual TLS with the run's CA), and enforces the stack's
    access control.

    Raises
    ------
    ValueError
        ``host`` runs no router of the stack, or the credentials lack its user.
    """
    if stack.routers is None or host not in stack.routers.hosts:
        hosts = [] if stack.routers is None else list(stack.routers.hosts)
        raise ValueError(f"--host: {host!r} runs no router of stack {stack.name!r} "
                         f"([routers] hosts = {hosts})")
    me = router_user(host)
    if me not in credentials.passwords:
        raise MissingCredentials(f"--credentials: {credentials.directory} has no user {me!r} "
                                 "(made for another stack, or the share of another host?)")
    credentials.require([me], f" (the router of host {host!r})")
    expected = [LAUNCHER_USER, *(process.id for process in stack.processes),
                *(router_user(other) for other in stack.routers.hosts)]
    missing = [user for user in expected if user not in credentials.passwords]
    if missing:
        raise MissingCredentials(f"--credentials: {credentials.dictionary_file}: the router "
                                 f"of host {host!r} needs every user's password, it lacks "
                                 f"{missing} (give it the share made for {host!r})")
    others = [other for other in stack.routers.hosts if other != host]
    tls = credentials.tls
    transport: dict[str, Any] = {"auth": {"usrpwd": {
        "user": me, "password": credentials.passwords[me],
        "dictionary_file": str(credentials.dictionary_file.resolve())}}}
    if tls is not None:
        transport["link"] = {"tls": tls.router_section(me)}
    return {
        "mode": "router",
        "listen": {"endpoints": list(listen or [stack.router_endpoint(host)])},
        "connect": {"endpoints": [stack.router_endpoint(other) for other in others],
                    "timeout_ms": -1, "exit_on_failure": False, "retry": dict(RETRY)},
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
        "transport": transport,
        "access_control": access_control(stack, certificates=tls is not None, routers=others),
    }


def client_config_dict(endpoint: str | Sequence[str], user: str, password: str, *,
                       tls: TlsFiles | None = None, multihost: bool = False) -> dict[str, Any]:
    """A client session of ``user`` against the router(s) at ``endpoint`` (nothing listens).

    With several endpoints the client reaches whichever router answers and goes over to
    another when its router goes away; ``tls`` adds the run's certificates (mutual TLS);
    ``multihost`` waits up to :data:`CLIENT_CONNECT_TIMEOUT_MS` for a router at start-up.
    """
    endpoints = [endpoint] if isinstance(endpoint, str) else list(endpoint)
    connect: dict[str, Any] = {"endpoints": endpoints}
    if multihost:
        connect.update({"timeout_ms": CLIENT_CONNECT_TIMEOUT_MS, "exit_on_failure": True,
                        "retry": dict(RETRY)})
    transport: dict[str, Any] = {"auth": {"usrpwd": {"user": user, "password": password}}}
    if tls is not None:
        transport["link"] = {"tls": tls.client_section(user)}
    return {
        "mode": "client",
        "connect": connect,
        "listen": {"endpoints": []},
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
        "transport": transport,
    }


def _make_certificates(files: TlsFiles, users: Sequence[str],
                       addresses: Mapping[str, Sequence[str]], days: int) -> None:
    """A CA of the run and a certificate per user (``CN`` = user; ``addresses`` become the
    subject alternative names of the routers' certificates). EC P-256, SHA-256."""
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

    files.directory.mkdir(parents=True, exist_ok=True)
    os.chmod(files.directory, 0o700)
    now = datetime.datetime.now(datetime.UTC)
    start, end = now - datetime.timedelta(minutes=10), now + datetime.timedelta(days=days)

    def pem_key(key: Any) -> str:
        return key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                                 serialization.NoEncryption()).decode()

    def pem(certificate: Any) -> str:
        return certificate.public_bytes(serialization.Encoding.PEM).decode()

    ca_key = ec.generate_private_key(ec.SECP256R1())
    ca_name = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME,
                                            f"pdmp run CA {secrets.token_hex(4)}")])
    ca = (x509.CertificateBuilder().subject_name(ca_name).issuer_name(ca_name)
          .public_key(ca_key.public_key()).serial_number(x509.random_serial_number())
          .not_valid_before(start).not_valid_after(end)
          .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
          .add_extension(x509.KeyUsage(digital_signature=True, key_cert_sign=True, crl_sign=True,
                                       content_commitment=False, key_encipherment=False,
                                       data_encipherment=False, key_agreement=False,
                                       encipher_only=False, decipher_only=False), critical=True)
          .add_extension(x509.SubjectKeyIdentifier.from_public_key(ca_key.public_key()),
                         critical=False)
          .sign(ca_key, hashes.SHA256()))
    _write_private(files.ca, pem(ca))
    for user in users:
        key = ec.generate_private_key(ec.SECP256R1())
        builder = (x509.CertificateBuilder()
                   .subject_name(x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, user)]))
                   .issuer_name(ca_name).public_key(key.public_key())
                   .serial_number(x509.random_serial_number())
                   .not_valid_before(start).not_valid_after(end)
                   .add_extension(x509.BasicConstraints(ca=False, path_length=None),
                                  critical=True)
                   .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH,
                                                         ExtendedKeyUsageOID.CLIENT_AUTH]),
                                  critical=False)
                   .add_extension(x509.AuthorityKeyIdentifier.from_issuer_public_key(
                       ca_key.public_key()), critical=False))
        names: list[Any] = []
        for address in dict.fromkeys(addresses.get(user, ())):
            try:
                names.append(x509.IPAddress(ipaddress.ip_address(address)))
            except ValueError:
                names.append(x509.DNSName(address))
        if names:
            builder = builder.add_extension(x509.SubjectAlternativeName(names), critical=False)
        _write_private(files.certificate(user), pem(builder.sign(ca_key, hashes.SHA256())))
        _write_private(files.key(user), pem_key(key))
