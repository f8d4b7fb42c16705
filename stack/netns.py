"""Hosts as Linux network namespaces on one machine, for the several-hosts tests and benches.

Each host is a network namespace (``ip netns add``) joined by a veth pair to a bridge that lives
in a "switch" namespace of its own, with the stack file's private address on the host's end.
Nothing of it is visible outside the namespaces; :meth:`HostNamespaces.close` ends what
:meth:`HostNamespaces.run` started and deletes every namespace (deleting a namespace deletes its
veth ends). Needs root and iproute2: :func:`namespaces_unavailable` says why not, for a skip.
"""

from __future__ import annotations

import contextlib
import os
import secrets
import shutil
import signal
import subprocess
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any


def _ip(*arguments: str, check: bool = True) -> subprocess.CompletedProcess:
    return subprocess.run(["ip", *arguments], capture_output=True, text=True, timeout=30,
                          check=check)


def namespaces_unavailable() -> str | None:
    """Why network namespaces cannot be made here (for a skip's reason), or None."""
    if shutil.which("ip") is None:
        return "no `ip` command (iproute2) on this machine"
    if os.geteuid() != 0:
        return "network namespaces need root (ip netns add)"
    probe = f"pdmpprobe{secrets.token_hex(2)}"
    made = _ip("netns", "add", probe, check=False)
    if made.returncode != 0:
        return f"ip netns add is not allowed here: {made.stderr.strip()}"
    _ip("netns", "del", probe, check=False)
    return None


class HostNamespaces:
    """One namespace per host on a bridge.

    Parameters
    ----------
    hosts : mapping of str to str
        Host name -> its IPv4 address (e.g. a stack file's ``[hosts]``).
    prefix_length : int
        Prefix length of every address (one subnet on the bridge).

    Attributes
    ----------
    names : dict of str to str
        Host -> its namespace's name (``pdmp<tag><host>``, the tag random per instance).
    links : dict of str to str
        Host -> the name of its veth end inside its namespace.
    """

    def __init__(self, hosts: Mapping[str, str], prefix_length: int = 24) -> None:
        if not hosts:
            raise ValueError("hosts: at least one host is needed")
        self.tag = secrets.token_hex(2)
        self.switch = f"pdmpsw{self.tag}"
        self.names = {host: f"pdmp{self.tag}{host}" for host in hosts}
        self.links: dict[str, str] = {}
        self.children: list[subprocess.Popen] = []
        self._made: list[str] = []
        try:
            self._make(hosts, prefix_length)
        except BaseException:
            self.close()
            raise

    def _make(self, hosts: Mapping[str, str], prefix_length: int) -> None:
        _ip("netns", "add", self.switch)
        self._made.append(self.switch)
        _ip("-n", self.switch, "link", "set", "lo", "up")
        _ip("-n", self.switch, "link", "add", "br0", "type", "bridge")
        _ip("-n", self.switch, "link", "set", "br0", "up")
        for index, (host, address) in enumerate(hosts.items()):
            namespace = self.names[host]
            _ip("netns", "add", namespace)
            self._made.append(namespace)
            inside, outside = f"h{self.tag}{index}", f"s{self.tag}{index}"
            _ip("link", "add", inside, "type", "veth", "peer", "name", outside)
            _ip("link", "set", inside, "netns", namespace)
            _ip("link", "set", outside, "netns", self.switch)
            _ip("-n", self.switch, "link", "set", outside, "master", "br0")
            _ip("-n", self.switch, "link", "set", outside, "up")
            _ip("-n", namespace, "addr", "add", f"{address}/{prefix_length}", "dev", inside)
            _ip("-n", namespace, "link", "set", inside, "up")
            _ip("-n", namespace, "link", "set", "lo", "up")
            self.links[host] = inside

    def prefix(self, host: str) -> list[str]:
        """The command prefix that runs a command inside ``host``'s namespace."""
        return ["ip", "netns", "exec", self.names[host]]

    def run(self, host: str, arguments: list[str], log: Path, cwd: Path | None = None,
            **popen: Any) -> subprocess.Popen:
        """``ip netns exec <host's namespace> python ARGUMENTS``, stderr to ``log``, stdout a
        pipe, in a session of its own (the pid is the command's own); ended by :meth:`close`."""
        stream = open(log, "w")  # noqa: SIM115 - the child holds it; closed here after Popen
        try:
            child = subprocess.Popen([*self.prefix(host), sys.executable, *arguments],
                                     stdout=subprocess.PIPE, stderr=stream,
                                     stdin=subprocess.DEVNULL, text=True, cwd=cwd,
                                     start_new_session=True, **popen)
        finally:
            stream.close()
        self.children.append(child)
        return child

    def set_link(self, host: str, up: bool) -> None:
        """Set ``host``'s link to the bridge up or down (a cable pulled and put back)."""
        _ip("-n", self.names[host], "link", "set", self.links[host], "up" if up else "down")

    def close(self) -> None:
        """End the children of :meth:`run` (SIGTERM, then SIGKILL after 15 s) and delete every
        namespace made; safe to call twice."""
        for child in self.children:
            if child.poll() is None:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(child.pid, signal.SIGTERM)
        for child in self.children:
            try:
                child.wait(15)
            except subprocess.TimeoutExpired:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(child.pid, signal.SIGKILL)
                child.wait(5)
            if child.stdout is not None:
                child.stdout.close()
        self.children.clear()
        for namespace in reversed(self._made):
            _ip("netns", "del", namespace, check=False)
        self._made.clear()
