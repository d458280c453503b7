"""Zenoh sessions and an rmw_zenoh-like node: publishers and subscriptions with tokens.

A `Context` is one Zenoh session (rmw_zenoh maps one ROS 2 context to one session) with the
entity counter node and entity ids come from. A `Node` declares its ``NN`` liveliness token;
its `Publisher` puts CDR on the topic's data key with the 33-byte attachment and declares an
``MP`` token; its `Subscription` listens on the topic with *any* type and hash, so payloads
of a wrong type, oversized or malformed ones are seen, counted and logged
(`Counters`) instead of silently ignored, and never raise into Zenoh.
"""

from __future__ import annotations

import json
import logging
import re
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from testbed.app.bridge import keys, messages
from testbed.app.bridge.mcap_log import McapLog
from testbed.core.config import ConfigError, check_range

log = logging.getLogger("fourcnet.bridge")
DEFAULT_QOS = keys.QoS()

_ENDPOINT = re.compile(r"^(tcp|udp|tls|quic|unixsock-stream)/\S+$")
_LOOPBACK = re.compile(r"^(tcp|udp|tls|quic)/(127\.\d+\.\d+\.\d+|localhost|\[::1\]):\d+$")


@dataclass(frozen=True)
class NetConfig:
    """Where a Zenoh session listens and what it connects to (peer mode, no router needed)."""

    listen: tuple[str, ...] = ("tcp/127.0.0.1:7447",)
    """Zenoh endpoints to listen on; loopback only unless `allow_remote`."""
    connect: tuple[str, ...] = ()
    """Zenoh endpoints to connect to (retried in the background until they answer)."""
    domain: int = 0
    """ROS_DOMAIN_ID: the first chunk of every key expression."""
    allow_remote: bool = False
    """Allow listening on non-loopback addresses (``--listen tcp/0.0.0.0:7447``)."""
    multicast: bool = False
    """UDP multicast scouting (rmw_zenoh disables it by default; tests need it off)."""

    def __post_init__(self) -> None:
        n = type(self).__name__
        check_range(n, "domain", self.domain, 0, 232)
        for field in ("listen", "connect"):
            for ep in getattr(self, field):
                if not _ENDPOINT.match(ep):
                    raise ConfigError(
                        f"{n}.{field}: {ep!r} is not a Zenoh endpoint like tcp/127.0.0.1:7447"
                    )
        for ep in self.listen:
            if not self.allow_remote and not _LOOPBACK.match(ep):
                raise ConfigError(
                    f"{n}.listen: {ep!r} is not a loopback address; the bridge listens on "
                    "127.0.0.1 by default, pass --allow-remote to listen elsewhere"
                )


def open_session(net: NetConfig) -> Any:
    """Return an open Zenoh peer session configured by ``net``."""
    import zenoh

    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps("peer"))
    conf.insert_json5("listen/endpoints", json.dumps(list(net.listen)))
    conf.insert_json5("connect/endpoints", json.dumps(list(net.connect)))
    conf.insert_json5("scouting/multicast/enabled", json.dumps(net.multicast))
    # Reconnect quickly to a bridge that is not up yet or restarted (defaults: 1 s doubling).
    conf.insert_json5(
        "connect/retry",
        json.dumps({"period_init_ms": 100, "period_max_ms": 500, "period_increase_factor": 1.5}),
    )
    try:
        return zenoh.open(conf)
    except Exception as exc:  # zenoh.ZError: address in use, bad endpoint, ...
        raise ConfigError(
            f"cannot open a Zenoh session listening on {list(net.listen)} ({exc}); is another "
            "bridge running on that port? choose another with --listen"
        ) from None


class Counters:
    """Thread-safe counts of rejected messages per (topic, reason), logged as they happen."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self.counts: dict[str, dict[str, int]] = {}

    def add(self, topic: str, reason: str, detail: str) -> None:
        """Count one rejected message on ``topic``; log the first few and every 100th."""
        with self._lock:
            per = self.counts.setdefault(topic, {})
            per[reason] = n = per.get(reason, 0) + 1
        if n <= 3 or n % 100 == 0:
            log.warning("rejected message #%d on %s (%s): %s", n, topic, reason, detail)

    def total(self, reason: str | None = None) -> int:
        """Return the rejections counted (of ``reason``, or all)."""
        with self._lock:
            return sum(
                v for per in self.counts.values() for r, v in per.items() if reason in (None, r)
            )


class Context:
    """One Zenoh session plus the counter that hands out node and entity ids."""

    def __init__(
        self,
        net: NetConfig,
        recorder: McapLog | None = None,
        log_time_ns: Callable[[], int] | None = None,
    ) -> None:
        self.net = net
        self.session = open_session(net)
        self.zid = str(self.session.zid())
        self.recorder = recorder
        self.log_time_ns = log_time_ns or time.time_ns
        self.rejected = Counters()
        self._ids = 0
        self._lock = threading.Lock()
        self._undeclare: list[Any] = []

    def next_id(self) -> int:
        """Return the next entity id of this session (nodes and entities share one counter)."""
        with self._lock:
            i = self._ids
            self._ids += 1
            return i

    def watch(self, callback: Callable[[bool, keys.Token], None]) -> None:
        """Call ``callback(alive, token)`` for every graph entity of this domain, present ones
        first; tokens that do not parse are skipped."""

        def on_sample(sample: Any) -> None:
            import zenoh

            try:
                tok = keys.Token.parse(str(sample.key_expr))
            except ValueError:
                return
            try:
                callback(sample.kind == zenoh.SampleKind.PUT, tok)
            except Exception:  # a handler bug must not kill Zenoh's thread
                log.exception("liveliness handler failed on %s", sample.key_expr)

        sub = self.session.liveliness().declare_subscriber(
            f"{keys.ADMIN_SPACE}/{self.net.domain}/**", on_sample, history=True
        )
        self._undeclare.append(sub)

    def close(self) -> None:
        """Undeclare everything and close the session (idempotent)."""
        for ent in reversed(self._undeclare):
            try:
                ent.undeclare()
            except Exception:  # already gone with a closed session
                pass
        self._undeclare.clear()
        if not self.session.is_closed():
            self.session.close()


class Node:
    """A ROS 2 node's presence on the graph: its token and its entities."""

    def __init__(self, ctx: Context, namespace: str, name: str) -> None:
        if namespace != "/":
            keys.check_name(namespace)
        self.ctx = ctx
        self.namespace = namespace
        self.name = name
        self.id = ctx.next_id()
        self.token = keys.Token(
            domain=ctx.net.domain,
            session=ctx.zid,
            node_id=self.id,
            entity_id=self.id,
            kind="NN",
            namespace=namespace,
            node=name,
        )
        ctx._undeclare.append(ctx.session.liveliness().declare_token(self.token.keyexpr()))

    def resolve(self, topic: str) -> str:
        """Return the fully qualified name of ``topic`` (relative names join the namespace)."""
        return keys.join_name(self.namespace, topic)

    def entity_token(self, kind: str, topic: str, ros_type: str, qos: keys.QoS) -> keys.Token:
        """Return the liveliness token of a new entity of this node."""
        return keys.Token(
            domain=self.ctx.net.domain,
            session=self.ctx.zid,
            node_id=self.id,
            entity_id=self.ctx.next_id(),
            kind=kind,
            namespace=self.namespace,
            node=self.name,
            topic=topic,
            ros_type=ros_type,
            type_hash=messages.type_hash(ros_type),
            qos=qos,
        )

    def publisher(
        self, topic: str, ros_type: str, qos: keys.QoS = DEFAULT_QOS, block: bool = False
    ) -> Publisher:
        """Return a publisher of ``ros_type`` on ``topic``; ``block`` waits for a full queue
        instead of dropping (rmw_zenoh does so for keep_all)."""
        return Publisher(self, self.resolve(topic), ros_type, qos, block)

    def subscription(
        self,
        topic: str,
        handlers: dict[str, Callable[[Any, Received], None]],
        qos: keys.QoS = DEFAULT_QOS,
        max_bytes: int = 1 << 20,
    ) -> Subscription:
        """Return a subscription on ``topic`` dispatching each accepted type to its handler."""
        full = self.resolve(topic)
        key = keys.topic_wildcard(self.ctx.net.domain, full)
        return Subscription(self, {full: handlers}, {full: qos}, max_bytes, key)

    def ordered_subscription(
        self,
        topics: dict[str, dict[str, Callable[[Any, Received], None]]],
        qos: dict[str, keys.QoS] | None = None,
        max_bytes: int = 1 << 20,
    ) -> Subscription:
        """Return one subscription for several topics of this node's namespace whose handlers
        run in publication order (see `Subscription`)."""
        if self.namespace == "/":
            raise ValueError("an ordered subscription needs a node namespace to listen under")
        full = {self.resolve(t): h for t, h in topics.items()}
        outside = [t for t in full if not t.startswith(self.namespace + "/")]
        if outside:
            raise ValueError(f"{outside} are not under the namespace {self.namespace}")
        q = {self.resolve(t): v for t, v in (qos or {}).items()}
        key = f"{self.ctx.net.domain}/{self.namespace.strip('/')}/**"
        return Subscription(self, full, q, max_bytes, key)


class Publisher:
    """Puts CDR messages on one topic's key with rmw_zenoh's attachment."""

    def __init__(
        self, node: Node, topic: str, ros_type: str, qos: keys.QoS, block: bool = False
    ) -> None:
        import zenoh

        ctx = node.ctx
        self.ctx = ctx
        self.topic = topic
        self.ros_type = ros_type
        self.key = keys.topic_key(ctx.net.domain, topic, ros_type, messages.type_hash(ros_type))
        self.token = node.entity_token("MP", topic, ros_type, qos)
        token_key = self.token.keyexpr()
        self.gid = keys.gid_of(token_key)
        best_effort = qos.reliability == "best_effort"
        options = dict(
            # rmw_zenoh blocks only for keep_all; a free-running server must never stall on a
            # slow subscriber, so it drops when the queue is full (lockstep blocks).
            congestion_control=(
                zenoh.CongestionControl.BLOCK
                if block or qos.history == "keep_all"
                else zenoh.CongestionControl.DROP
            ),
            reliability=zenoh.Reliability.BEST_EFFORT
            if best_effort
            else zenoh.Reliability.RELIABLE,
        )
        if qos.durability == "transient_local":
            # As rmw_zenoh declares a transient-local publisher: zenoh-ext's advanced publisher
            # caching the last `depth` samples for late joiners' history queries, detectable
            # through its liveliness token, with sample-miss detection when reliable.
            import zenoh.ext as zext

            self._pub = zext.declare_advanced_publisher(
                ctx.session,
                self.key,
                cache=zext.CacheConfig(max_samples=max(1, qos.depth)),
                publisher_detection=True,
                sample_miss_detection=(
                    None if best_effort else zext.MissDetectionConfig(sporadic_heartbeat=1.0)
                ),
                **options,
            )
        else:
            self._pub = ctx.session.declare_publisher(self.key, **options)
        ctx._undeclare.append(self._pub)
        self._probe: Any = None
        ctx._undeclare.append(ctx.session.liveliness().declare_token(token_key))
        self._lock = threading.Lock()
        self.sequence = 0
        self.bytes_sent = 0

    @property
    def matched(self) -> bool:
        """Return whether a subscriber of another session matches this topic's key.

        A plain publisher on the same key that never puts and reaches only remote sessions
        answers (the advanced publisher has no matching status in Python, and a stack's own
        namespace-wide subscription must not count)."""
        import zenoh

        if self._probe is None:
            self._probe = self.ctx.session.declare_publisher(
                self.key, allowed_destination=zenoh.Locality.REMOTE
            )
            self.ctx._undeclare.append(self._probe)
        return bool(self._probe.matching_status.matching)

    def publish(self, msg: Any) -> bytes:
        """Serialize and send ``msg``; return its CDR bytes."""
        data = messages.encode(msg)
        self.publish_cdr(data)
        return data

    def publish_cdr(self, data: bytes) -> None:
        """Send already-serialized CDR ``data`` (the caller guarantees its type)."""
        with self._lock:
            self.sequence += 1
            now = time.time_ns()
            att = keys.Attachment(self.sequence, now, self.gid).encode()
            self._pub.put(data, attachment=att)
            self.bytes_sent += len(data)
        rec = self.ctx.recorder
        if rec is not None:
            rec.write(self.topic, self.ros_type, data, self.ctx.log_time_ns(), now)


@dataclass
class Received:
    """What arrived with a message besides its fields."""

    ros_type: str
    key: str
    attachment: keys.Attachment | None
    recv_ns: int
    """Wall-clock receive time, ns since the Unix epoch."""
    size: int
    """Payload bytes."""

    @property
    def latency_ns(self) -> int | None:
        """Return publish-to-receive wall time in ns (same host clocks), or None."""
        return None if self.attachment is None else self.recv_ns - self.attachment.source_timestamp


class Subscription:
    """Receives one or more topics with any type on one Zenoh subscriber; accepted types go
    to their handlers, the rest is counted as wrong type, oversized, malformed, invalid or
    bad attachment.

    One Zenoh subscriber runs its callbacks one at a time in arrival order, while separate
    subscribers may run concurrently on different threads: a group of topics that must be
    seen in publication order (a tick's odom before its scan) shares one subscription.
    """

    def __init__(
        self,
        node: Node,
        topics: dict[str, dict[str, Callable[[Any, Received], None]]],
        qos: dict[str, keys.QoS],
        max_bytes: int,
        key: str,
    ) -> None:
        ctx = node.ctx
        self.ctx = ctx
        self.max_bytes = int(max_bytes)
        self._handlers: dict[str, dict[tuple[str, str], tuple[str, Callable]]] = {}
        for topic, handlers in topics.items():
            self._handlers[topic] = {
                (keys.dds_type_name(t), messages.type_hash(t)): (t, h) for t, h in handlers.items()
            }
            for t in handlers:
                tok = node.entity_token("MS", topic, t, qos.get(topic, DEFAULT_QOS))
                ctx._undeclare.append(ctx.session.liveliness().declare_token(tok.keyexpr()))
        self.received = 0
        import zenoh

        # Remote only: a stack must not hear its own cmd_vel on a namespace-wide key.
        self._sub = ctx.session.declare_subscriber(
            key, self._on_sample, allowed_origin=zenoh.Locality.REMOTE
        )
        ctx._undeclare.append(self._sub)

    def _on_sample(self, sample: Any) -> None:
        recv_ns = time.time_ns()
        key = str(sample.key_expr)
        rejected = self.ctx.rejected
        try:
            head, dds, thash = key.rsplit("/", 2)
            topic = "/" + head.split("/", 1)[1] if "/" in head else "/"
            handlers = self._handlers.get(topic)
            if handlers is None:  # another topic under a group's wildcard: not ours
                return
            data = sample.payload.to_bytes()
            if len(data) > self.max_bytes:
                rejected.add(topic, "oversized", f"{len(data)} bytes > {self.max_bytes}")
                return
            entry = handlers.get((dds, thash))
            if entry is None:
                want = ", ".join(sorted(d for d, _ in handlers))
                rejected.add(topic, "wrong_type", f"{dds}/{thash[:14]}… (accepts {want})")
                return
            ros_type, handler = entry
            att = None
            if sample.attachment is not None:
                try:
                    att = keys.Attachment.decode(sample.attachment.to_bytes())
                except ValueError as exc:
                    rejected.add(topic, "bad_attachment", str(exc))
            try:
                msg = messages.decode(data, ros_type)
            except messages.MessageError as exc:
                rejected.add(topic, "malformed", str(exc))
                return
            info = Received(ros_type, key, att, recv_ns, len(data))
            try:
                handler(msg, info)
            except messages.MessageError as exc:
                rejected.add(topic, "invalid", str(exc))
                return
            self.received += 1
            rec = self.ctx.recorder
            if rec is not None:
                src = att.source_timestamp if att is not None else recv_ns
                rec.write(topic, ros_type, data, self.ctx.log_time_ns(), src)
        except Exception as exc:  # never let a bad sample raise into Zenoh's thread
            rejected.add(key, "handler_error", f"{type(exc).__name__}: {exc}")
            log.exception("subscription handler failed on %s", key)
