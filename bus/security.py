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
"""

from __future__ import annotations

import json
import os
import secrets
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

from bus.stackfile import StackSpec

__all__ = ["LAUNCHER_USER", "RunCredentials", "access_control", "router_config_dict",
           "client_config_dict"]

LAUNCHER_USER: Final = "launcher"
_ROUTER_USER: Final = "router"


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
        The router's endpoint, ``tcp/127.0.0.1:PORT``.
    """

    directory: Path
    passwords: Mapping[str, str]
    endpoint: str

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

    @property
    def dictionary_file(self) -> Path:
        """The router's ``usrpwd`` dictionary."""
        return self.directory / "users.txt"

    def client_file(self, user: str) -> Path:
        """The client configuration file of ``user`` (``PDMP_ZENOH_CONFIG`` of its process).

        Raises
        ------
        KeyError
            An unknown user.
        """
        if user not in self.passwords:
            raise KeyError(f"no credentials for {user!r}; known: {sorted(self.passwords)}")
        return self.directory / f"{user}.json5"


def _write_private(path: Path, text: str) -> None:
    descriptor = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(descriptor, "w") as stream:
        stream.write(text)
    os.chmod(path, 0o600)


def access_control(stack: StackSpec, stand_in_for: Sequence[str] = ()) -> dict[str, Any]:
    """The router's ``access_control`` section for ``stack``.

    Parameters
    ----------
    stack : StackSpec
        Each process's ``inputs`` and ``outputs`` become its rules.
    stand_in_for : sequence of str
        Process ids whose outputs the launcher itself publishes (processes it does not start).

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
        subjects.append({"id": user, "usernames": [user]})
        policies.append({"rules": ids, "subjects": [user]})

    for process in stack.processes:
        inputs, outputs = stack.declared(process)
        grant(process.id, inputs, outputs)
    stood_in = [key for process in stack.processes if process.id in set(stand_in_for)
                for key in stack.declared(process)[1]]
    grant(LAUNCHER_USER, [f"{stack.namespace}/**"], list(dict.fromkeys(stood_in)))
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


def client_config_dict(endpoint: str, user: str, password: str) -> dict[str, Any]:
    """A client session of ``user`` against the router at ``endpoint`` (nothing listens)."""
    return {
        "mode": "client",
        "connect": {"endpoints": [endpoint]},
        "listen": {"endpoints": []},
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
        "transport": {"auth": {"usrpwd": {"user": user, "password": password}}},
    }
