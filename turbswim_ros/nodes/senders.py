"""Which publishers a topic accepts: the graph's own nodes, pinned by their GID at first sight.

A process on the same DDS domain can publish a well-formed message of exactly
the step a node expects before the real one (docs/protocol.md, threat model).
Without DDS-Security (absent from the PyPI Fast DDS build) a sender cannot be
authenticated, but it can be *identified*: every message carries its
publisher's GID (``MessageInfo['publisher_gid']``), and the ROS graph says
which node owns each GID (``get_publishers_info_by_topic``). A
:class:`SenderPin` accepts a topic's messages only from the publishers of the
nodes named in ``roles`` (the graph's fixed names: ``flow_solver``,
``learner``, ``swimmer_<k>``), one publisher per name, pinned at its first
message; every other sender is refused with a reason: a node of another
name, or a second publisher under a name already pinned (an impostor started
after the real node). Two publishers of one graph name seen at once, before
either is pinned (another graph on the same domain id, or an impostor started
first), cannot be told apart: :class:`PinConflict`, which stops the node with
that reason. Messages of a publisher whose node the ROS graph cannot name yet
(its discovery lags its data) are held, in order, until it can, or refused
after ``patience_s``.

What this cannot stop: an impostor with a graph name whose first message
comes before the real node is discovered at all; the real node is then
refused as the second publisher, and the run stops at a timeout that names
what is missing (never a silent change).
"""

from __future__ import annotations

import time
from typing import Any, Callable, Hashable, Iterable, Mapping

__all__ = ["PinConflict", "SenderPin", "gid_of"]

UNKNOWN_NAME = "_NODE_NAME_UNKNOWN_"
"""The node name the ROS graph gives an endpoint whose node it has not discovered yet."""


class PinConflict(RuntimeError):
    """Two publishers claim one graph name on a topic before either is pinned: the node must stop."""


def gid_of(info: Mapping[str, Any] | None) -> bytes:
    """The publisher GID of an rclpy ``MessageInfo`` (empty when the middleware gives none)."""
    gid = (info or {}).get("publisher_gid") or {}
    return bytes(gid.get("data") or b"")


class SenderPin:
    """The accepted publishers of one topic: node name -> role, one GID per name, pinned on first sight.

    ``lookup(topic)`` is the node's ``get_publishers_info_by_topic``. :meth:`offer`
    takes one message (any item) with its publisher's GID and returns what
    can be acted on now, in arrival order: ``(item, role, None)`` to accept
    (``role`` is ``roles[name]``, e.g. a shard id) or ``(item, None, reason)``
    to refuse. :meth:`release` (called at every spin) does the same for held
    messages whose publisher has been identified since, or waited too long.
    """

    def __init__(self, topic: str, roles: Mapping[str, Hashable], lookup: Callable[[str], Iterable[Any]],
                 *, patience_s: float = 10.0, clock: Callable[[], float] = time.monotonic) -> None:
        self.topic, self.roles, self.lookup = topic, dict(roles), lookup
        self.patience_s, self.clock = patience_s, clock
        self.pinned: dict[bytes, Hashable] = {}               # gid -> role
        self.by_name: dict[str, bytes] = {}                   # node name -> its pinned gid
        self.refused: dict[bytes, str] = {}                   # gid -> why its messages are refused
        self.held: list[tuple[float, bytes, Any]] = []        # (since, gid, item), arrival order

    def offer(self, gid: bytes, item: Any) -> list[tuple[Any, Hashable, str | None]]:
        """One message of publisher ``gid``: what to accept or refuse now (possibly held ones too)."""
        self.held.append((self.clock(), gid, item))
        return self.release()

    def release(self) -> list[tuple[Any, Hashable, str | None]]:
        """The held messages that can be decided now, in arrival order (a publisher's stay in order)."""
        if not self.held:
            return []
        out, still, waiting = [], [], set()
        now = self.clock()
        for since, gid, item in self.held:
            verdict = None if gid in waiting else self._verdict(gid)
            if verdict is None and now - since > self.patience_s:
                verdict = (None, f"publisher {gid.hex()[:12]}… not identified by the ROS graph within "
                                 f"{self.patience_s:g} s")
            if verdict is None:
                waiting.add(gid)                 # later messages of this publisher wait behind it
                still.append((since, gid, item))
            else:
                role, reason = verdict
                out.append((item, role, reason))
        self.held = still
        return out

    def expire(self) -> list[tuple[Any, Hashable, str | None]]:
        """At the end: decide what can be, refuse the rest (their publisher was never named)."""
        decided = self.release()
        decided += [(item, None, f"publisher {gid.hex()[:12]}… not identified by the ROS graph before "
                                 "the node finished") for _, gid, item in self.held]
        self.held = []
        return decided

    @property
    def waiting(self) -> int:
        """Messages held for a publisher the ROS graph has not named yet."""
        return len(self.held)

    def _verdict(self, gid: bytes) -> tuple[Hashable, str | None] | None:
        """``(role, None)``, ``(None, reason)``, or None while the publisher cannot be named."""
        if gid in self.pinned:
            return self.pinned[gid], None
        if gid in self.refused:
            return None, self.refused[gid]
        if not gid:
            return self._refuse(gid, "no publisher GID in the message info")
        endpoints = list(self.lookup(self.topic))
        for endpoint in endpoints:
            if bytes(endpoint.endpoint_gid) != gid:
                continue
            name = endpoint.node_name
            if name == UNKNOWN_NAME:
                return None
            where = f"{endpoint.node_namespace.rstrip('/')}/{name}"
            if name not in self.roles:
                return self._refuse(gid, f"published by {where}, not a node of this graph on {self.topic} "
                                         f"(accepted: {', '.join(sorted(self.roles))})")
            if name in self.by_name:
                return self._refuse(gid, f"a second publisher named {where} (the graph's one is pinned)")
            claims = sum(e.node_name == name for e in endpoints)
            if claims > 1:
                raise PinConflict(f"{claims} publishers named {where} on {self.topic}: another graph on this "
                                  "domain (give each its own ROS_DOMAIN_ID) or an impostor; the graph's "
                                  "messages cannot be told apart")
            self.by_name[name] = gid
            self.pinned[gid] = self.roles[name]
            return self.roles[name], None
        return None                              # data before discovery: wait for the graph

    def _refuse(self, gid: bytes, reason: str) -> tuple[None, str]:
        self.refused[gid] = reason
        return None, reason
