"""A test bed of network namespaces: one host per robot, the master on another, a bridge.

Each "host" is a network namespace with a veth pair whose other end is attached to a bridge
in a hub namespace; all of them are created by :class:`Testbed` under a unique prefix and
deleted by :meth:`Testbed.close`, so nothing touches the machine's own interfaces. Addresses
are in ``10.<a>.<b>.0/24`` (a private range chosen at random per test bed).

Loss: ``tc netem`` (and ``tbf``) are not in every kernel (this machine's says "qdisc kind
unknown"), so :meth:`Testbed.drop` uses an nftables rule in the host's namespace,
``meta l4proto tcp numgen random mod 100 < P drop`` on its output: ROS's TCP then retransmits,
which is what a lossy WiFi link looks like to rospy (delays, late messages).
"""
import os
import random
import shutil
import subprocess


class NetnsUnavailable(RuntimeError):
    """Network namespaces (or ``ip``/``nft``) cannot be used here; the message says why."""


def _run(cmd, check=True):
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=30)
    if check and p.returncode != 0:
        raise RuntimeError("%s: %s" % (" ".join(cmd), (p.stderr or p.stdout).strip()))
    return p


def available():
    """None if namespaces, veth, bridges and nftables work here; else the reason (one line)."""
    if os.geteuid() != 0:
        return "network namespaces need root (CAP_NET_ADMIN); this test runs as uid %d" % os.geteuid()
    for tool in ("ip", "nft"):
        if shutil.which(tool) is None:
            return "%s is not installed (Debian: %s)" % (tool, "iproute2" if tool == "ip" else "nftables")
    name = "fgchk%d" % random.randrange(10**6)
    p = _run(["ip", "netns", "add", name], check=False)
    if p.returncode != 0:
        return "ip netns add is not permitted here: %s" % p.stderr.strip()
    try:
        p = _run(["ip", "netns", "exec", name, "nft", "add", "table", "inet", "probe"], check=False)
        if p.returncode != 0:
            return "nftables does not work in a namespace here: %s" % p.stderr.strip()
    finally:
        _run(["ip", "netns", "del", name], check=False)
    return None


class Testbed:
    """Namespaces ``PREFIX-hub`` (bridge) and one per host, with addresses on one /24."""

    def __init__(self, hosts):
        self.prefix = "fg%04d" % random.randrange(10**4)
        a, b = random.randrange(64, 250), random.randrange(1, 250)
        self.net = "10.%d.%d" % (a, b)
        self.hub = self.prefix + "-hub"
        self.ip = {}
        self.namespaces = []
        try:
            self._ns(self.hub)
            br = self.prefix + "br"
            _run(["ip", "-n", self.hub, "link", "add", br, "type", "bridge"])
            _run(["ip", "-n", self.hub, "link", "set", br, "up"])
            for i, host in enumerate(hosts):
                ns = self.ns(host)
                self._ns(ns)
                inner, outer = "%sh%d" % (self.prefix, i), "%sv%d" % (self.prefix, i)
                _run(["ip", "link", "add", inner, "netns", ns, "type", "veth", "peer", "name", outer,
                      "netns", self.hub])
                _run(["ip", "-n", self.hub, "link", "set", outer, "master", br])
                _run(["ip", "-n", self.hub, "link", "set", outer, "up"])
                self.ip[host] = "%s.%d" % (self.net, 10 + i)
                _run(["ip", "-n", ns, "addr", "add", self.ip[host] + "/24", "dev", inner])
                _run(["ip", "-n", ns, "link", "set", inner, "up"])
        except Exception:
            self.close()
            raise

    def ns(self, host):
        return "%s-%s" % (self.prefix, host)

    def _ns(self, name):
        _run(["ip", "netns", "add", name])
        self.namespaces.append(name)
        _run(["ip", "-n", name, "link", "set", "lo", "up"])

    def command(self, host, cmd):
        """``cmd`` run inside ``host``'s namespace."""
        return ["ip", "netns", "exec", self.ns(host)] + list(cmd)

    def drop(self, host, percent):
        """Drop ``percent`` % of the TCP packets ``host`` sends (nftables, random per packet)."""
        ns = self.ns(host)
        _run(["ip", "netns", "exec", ns, "nft", "add", "table", "inet", "fgloss"])
        _run(["ip", "netns", "exec", ns, "nft", "add", "chain", "inet", "fgloss", "out",
              "{ type filter hook output priority 0 ; }"])
        _run(["ip", "netns", "exec", ns, "nft", "add", "rule", "inet", "fgloss", "out", "meta", "l4proto", "tcp",
              "numgen", "random", "mod", "100", "<", str(int(percent)), "counter", "drop"])

    def clear(self, host):
        """Remove the loss rule of ``host`` (if any)."""
        _run(["ip", "netns", "exec", self.ns(host), "nft", "delete", "table", "inet", "fgloss"], check=False)

    def dropped(self, host):
        """Packets the loss rule of ``host`` dropped so far (0 without one)."""
        p = _run(["ip", "netns", "exec", self.ns(host), "nft", "list", "chain", "inet", "fgloss", "out"], check=False)
        if p.returncode != 0:
            return 0
        for tok_line in p.stdout.splitlines():
            if "counter packets" in tok_line:
                parts = tok_line.split()
                return int(parts[parts.index("packets") + 1])
        return 0

    def close(self):
        for name in reversed(self.namespaces):
            _run(["ip", "netns", "del", name], check=False)
        self.namespaces = []
