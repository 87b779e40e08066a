"""Hosts of a test's own in Linux network namespaces: the rig PC and the control PC on one
machine, joined by a network that only the kernel's real stack carries (issue 16).

`Segment` makes one namespace per host, each with a veth pair to a bridge in the root namespace
(the lab's switch), an address 10.<net>.0.<n>/24 and a multicast route -- DDS discovers over
multicast. The bridge floods multicast (snooping off: no querier on it). `link(host, False)` is
pulling that host's cable (`ip link set <its switch port> down`). Needs root (CAP_NET_ADMIN);
`unavailable()` says why not where it is not permitted. Everything made is removed by `close()`.
"""
from __future__ import annotations

import os
import shutil
import signal
import subprocess
import time
from typing import Optional, Sequence


class NetnsError(RuntimeError):
    """A namespace, link or address could not be made (the command and what it said)."""


def _ip(*args: str, ns: Optional[str] = None) -> None:
    cmd = ["ip", *(("netns", "exec", ns, "ip") if ns else ()), *args]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=30)
    if done.returncode != 0:
        raise NetnsError(f"{' '.join(cmd)}: {done.stderr.strip() or done.stdout.strip()}")


def no_nft() -> str:
    """Why datagrams cannot be dropped on a host here ('' if they can): nftables missing."""
    return "" if shutil.which("nft") else "no `nft` (Debian's nftables) for the loss on the link"


def unavailable() -> str:
    """Why network namespaces cannot be made here ('' if they can): not root, no `ip`, or the
    kernel refusing (a container without CAP_NET_ADMIN)."""
    if shutil.which("ip") is None:
        return "no `ip` command (Debian's iproute2)"
    if os.geteuid() != 0:
        return "network namespaces need root (CAP_NET_ADMIN); CI runs as root"
    probe = f"hydprobe{os.getpid()}"
    try:
        _ip("netns", "add", probe)
    except NetnsError as exc:
        return f"the kernel refused a network namespace: {exc}"
    finally:
        subprocess.run(["ip", "netns", "del", probe], capture_output=True)
    return ""


class Segment:
    """Hosts (network namespaces) on one bridge; see the module docstring.

    `hosts`: their names, e.g. ("rig", "control"); `tag`: a short word that keeps this
    segment's names apart from another test session's (its interface names must stay within
    the kernel's 15 characters)."""

    def __init__(self, hosts: Sequence[str], tag: Optional[str] = None, net: Optional[int] = None):
        self.tag = tag or f"h{os.getpid() % 100000}"
        self.net = net if net is not None else 100 + os.getpid() % 100
        self.hosts = list(hosts)
        self.bridge = f"{self.tag}br"
        self._made: list[str] = []
        self._bridge_made = False
        try:
            _ip("link", "add", self.bridge, "type", "bridge", "mcast_snooping", "0")
            self._bridge_made = True
            _ip("link", "set", self.bridge, "up")
            for i, host in enumerate(self.hosts):
                self._add_host(i, host)
        except BaseException:
            self.close()
            raise

    def namespace(self, host: str) -> str:
        return f"{self.tag}-{host}"

    def port(self, host: str) -> str:
        """The switch side of `host`'s cable (in the root namespace)."""
        return f"{self.tag}p{self.hosts.index(host)}"

    def address(self, host: str) -> str:
        return f"10.{self.net}.0.{self.hosts.index(host) + 1}"

    def prefix(self, host: str) -> list[str]:
        """The command prefix that runs a program on `host` (it execs the program)."""
        return ["ip", "netns", "exec", self.namespace(host)]

    def _add_host(self, i: int, host: str) -> None:
        ns, port, inside = self.namespace(host), self.port(host), f"{self.tag}e{i}"
        _ip("netns", "add", ns)
        self._made.append(ns)
        _ip("link", "add", port, "type", "veth", "peer", "name", inside)
        _ip("link", "set", inside, "netns", ns)
        _ip("link", "set", port, "master", self.bridge)
        _ip("link", "set", port, "up")
        _ip("link", "set", "lo", "up", ns=ns)
        _ip("addr", "add", f"{self.address(host)}/24", "dev", inside, ns=ns)
        _ip("link", "set", inside, "up", ns=ns)
        # DDS discovery sends to 239.255.0.1: without a route for multicast it cannot leave
        _ip("route", "add", "224.0.0.0/4", "dev", inside, ns=ns)

    def link(self, host: str, up: bool) -> float:
        """Plug (`up`) or pull `host`'s cable; the steady-clock time [s] (time.monotonic, the
        same clock in every namespace) at which the `ip` command that did it returned."""
        _ip("link", "set", self.port(host), "up" if up else "down")
        return time.monotonic()

    def pids(self, host: str) -> list[int]:
        """The processes running in `host`'s namespace."""
        done = subprocess.run(["ip", "netns", "pids", self.namespace(host)], capture_output=True,
                              text=True)
        return [int(p) for p in done.stdout.split()]

    def drop(self, host: str, per_mille: int) -> None:
        """Lose `per_mille` of every 1000 UDP datagrams into and out of `host`, at random
        (nftables' numgen in the host's namespace: tc netem, the usual tool, is not in this
        kernel); 0 removes the rule."""
        ns = self.namespace(host)
        subprocess.run(["ip", "netns", "exec", ns, "nft", "delete", "table", "inet", "hydloss"],
                       capture_output=True)
        if per_mille <= 0:
            return
        rules = ["table inet hydloss {"]
        for hook in ("input", "output"):
            rules += [f"  chain {hook} {{ type filter hook {hook} priority 0; policy accept;",
                      f"    meta l4proto udp numgen random mod 1000 < {int(per_mille)} drop", "  }"]
        rules.append("}")
        done = subprocess.run(["ip", "netns", "exec", ns, "nft", "-f", "-"], input="\n".join(rules),
                              capture_output=True, text=True)
        if done.returncode != 0:
            raise NetnsError(f"nft in {ns}: {done.stderr.strip()}")

    def close(self) -> None:
        """Kill what still runs on the hosts (a launcher's nodes outlive a launcher killed in
        its stop -- they are sessions of their own), remove the namespaces (their veth ends go
        with them) and the bridge."""
        for ns in reversed(self._made):
            host = ns[len(self.tag) + 1:]
            for pid in self.pids(host):
                try:
                    os.kill(pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
            subprocess.run(["ip", "netns", "del", ns], capture_output=True)
        self._made.clear()
        if self._bridge_made:
            subprocess.run(["ip", "link", "del", self.bridge], capture_output=True)
            self._bridge_made = False

    def __enter__(self) -> "Segment":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
