"""rmw_zenoh's naming on the wire: data key expressions, liveliness tokens, QoS, attachments.

Follows ``docs/design.md`` of ros2/rmw_zenoh (sections "Topic and Service name mapping to
Zenoh key expressions" and "Graph Cache") and its ``qos_to_keyexpr`` / ``AttachmentData``:

- data key: ``<domain_id>/<fully qualified name without the leading />/<DDS type name>/
  <RIHS01 type hash>``, e.g. ``0/robot1/chatter/std_msgs::msg::dds_::String_/RIHS01_df66…``;
- liveliness token: ``@ros2_lv/<domain>/<session id>/<node id>/<entity id>/<kind>/
  <enclave>/<namespace>/<node name>[/<topic>/<type>/<hash>/<qos>]`` with every ``/`` inside a
  component replaced by ``%`` (``%`` alone for the root namespace and an unset enclave);
- attachment of every sample: int64 sequence number, int64 source timestamp (ns since the
  Unix epoch), then the 16-byte publisher GID as a length-prefixed byte string, all in
  zenoh-ext's serialization (little endian, VLE lengths): 33 bytes.

Pure Python, no Zenoh import: `transport` uses these strings; tests check them against the
design document's examples.
"""

from __future__ import annotations

import hashlib
import re
import struct
from dataclasses import dataclass

ADMIN_SPACE = "@ros2_lv"
KINDS = {"node": "NN", "publisher": "MP", "subscription": "MS", "service": "SS", "client": "SC"}
GID_SIZE = 16  # bytes, RMW_GID_STORAGE_SIZE as rmw_zenoh sends it
ATTACHMENT_SIZE = 33  # bytes: 8 + 8 + 1 + 16
_TOKEN = r"[A-Za-z_][A-Za-z0-9_]*"
_NAME = re.compile(rf"^(/{_TOKEN})+$")
_TYPE = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)/(msg|srv|action)/([A-Za-z][A-Za-z0-9_]*)$")

# ROS 2 enum values (rmw/types.h) written into the QoS component of a token.
_RELIABILITY = {"reliable": 1, "best_effort": 2}
_DURABILITY = {"transient_local": 1, "volatile": 2}
_HISTORY = {"keep_last": 1, "keep_all": 2}


def check_name(name: str) -> str:
    """Return ``name`` if it is a fully qualified ROS 2 name (``/a/b``); raise ValueError."""
    if not isinstance(name, str) or not _NAME.match(name):
        raise ValueError(
            f"{name!r} is not a fully qualified ROS 2 name: use '/'-separated tokens of "
            "letters, digits and '_' that do not start with a digit, e.g. '/robot0/scan'"
        )
    return name


def join_name(namespace: str, name: str) -> str:
    """Return the fully qualified name of ``name`` under ``namespace`` (``/`` = root)."""
    ns = namespace.rstrip("/")
    full = name if name.startswith("/") else f"{ns}/{name}"
    return check_name(full)


def dds_type_name(ros_type: str) -> str:
    """Return the DDS type name rmw_zenoh puts in keys: ``pkg/msg/T`` -> ``pkg::msg::dds_::T_``."""
    m = _TYPE.match(ros_type)
    if not m:
        raise ValueError(f"{ros_type!r} is not a ROS 2 interface name like 'std_msgs/msg/String'")
    pkg, kind, typ = m.groups()
    return f"{pkg}::{kind}::dds_::{typ}_"


def ros_type_name(dds: str) -> str:
    """Return ``pkg/msg/T`` of a DDS type name ``pkg::msg::dds_::T_``; raise ValueError."""
    parts = dds.split("::")
    if len(parts) != 4 or parts[2] != "dds_" or not parts[3].endswith("_"):
        raise ValueError(f"{dds!r} is not a DDS type name like 'std_msgs::msg::dds_::String_'")
    return f"{parts[0]}/{parts[1]}/{parts[3][:-1]}"


def mangle(name: str) -> str:
    """Return ``name`` with every ``/`` replaced by ``%`` (a liveliness token component)."""
    return name.replace("/", "%")


def topic_key(domain: int, topic: str, ros_type: str, type_hash: str) -> str:
    """Return the data key expression of ``topic`` (fully qualified) with type and hash."""
    check_name(topic)
    return f"{int(domain)}/{topic.strip('/')}/{dds_type_name(ros_type)}/{type_hash}"


def topic_wildcard(domain: int, topic: str) -> str:
    """Return the key expression matching ``topic`` with any type and hash (two chunks)."""
    check_name(topic)
    return f"{int(domain)}/{topic.strip('/')}/*/*"


@dataclass(frozen=True)
class QoS:
    """The QoS an entity declares; rmw_zenoh writes it into the entity's liveliness token."""

    reliability: str = "reliable"
    """reliable or best_effort."""
    durability: str = "volatile"
    """volatile or transient_local."""
    history: str = "keep_last"
    """keep_last or keep_all."""
    depth: int = 10
    """Samples kept for keep_last (messages)."""

    def __post_init__(self) -> None:
        for field, table in (
            ("reliability", _RELIABILITY),
            ("durability", _DURABILITY),
            ("history", _HISTORY),
        ):
            if getattr(self, field) not in table:
                raise ValueError(f"QoS.{field} = {getattr(self, field)!r}; choose {sorted(table)}")
        if not 0 <= self.depth < 2**31:
            raise ValueError(f"QoS.depth = {self.depth!r} is out of range [0, 2**31)")

    def keyexpr(self) -> str:
        """Return rmw_zenoh's compact QoS string; components equal to its defaults stay empty.

        rmw_zenoh's defaults: reliable, volatile, keep_last, depth 42, infinite deadline,
        lifespan and lease, automatic liveliness (only the first four are ever set here).
        """
        rel = "" if self.reliability == "reliable" else str(_RELIABILITY[self.reliability])
        dur = "" if self.durability == "volatile" else str(_DURABILITY[self.durability])
        hist = "" if self.history == "keep_last" else str(_HISTORY[self.history])
        depth = "" if self.depth == 42 else str(self.depth)
        return f"{rel}:{dur}:{hist},{depth}:,:,:,,"

    @classmethod
    def parse(cls, text: str) -> QoS:
        """Return the QoS of a token's QoS component; raise ValueError when malformed."""
        parts = text.split(":")
        if len(parts) != 6 or len(parts[2].split(",")) != 2:
            raise ValueError(f"{text!r} is not an rmw_zenoh QoS component")
        inv = {
            name: {str(v): k for k, v in table.items()}
            for name, table in (
                ("reliability", _RELIABILITY),
                ("durability", _DURABILITY),
                ("history", _HISTORY),
            )
        }
        hist, depth = parts[2].split(",")
        try:
            return cls(
                reliability=inv["reliability"][parts[0]] if parts[0] else "reliable",
                durability=inv["durability"][parts[1]] if parts[1] else "volatile",
                history=inv["history"][hist] if hist else "keep_last",
                depth=int(depth) if depth else 42,
            )
        except (KeyError, ValueError):
            raise ValueError(f"{text!r} is not an rmw_zenoh QoS component") from None


@dataclass(frozen=True)
class Token:
    """One graph entity's liveliness token (a node, or a publisher/subscription on a topic)."""

    domain: int
    session: str
    """The Zenoh session id as 32 lowercase hex digits."""
    node_id: int
    entity_id: int
    kind: str
    """NN, MP, MS, SS or SC."""
    namespace: str
    """The node's namespace, ``/`` for the root."""
    node: str
    """The node's name."""
    topic: str | None = None
    """Fully qualified topic name (None for a node)."""
    ros_type: str | None = None
    type_hash: str | None = None
    qos: QoS | None = None
    enclave: str = ""
    """The SROS enclave ('' = unset, written as ``%``)."""

    def keyexpr(self) -> str:
        """Return the token's key expression."""
        if self.kind not in KINDS.values():
            raise ValueError(f"Token.kind = {self.kind!r}; choose one of {sorted(KINDS.values())}")
        parts = [
            ADMIN_SPACE,
            str(self.domain),
            self.session,
            str(self.node_id),
            str(self.entity_id),
            self.kind,
            mangle(self.enclave) or "%",
            mangle(self.namespace.rstrip("/")) or "%",
            self.node,
        ]
        if self.kind != "NN":
            if self.topic is None or self.ros_type is None or self.type_hash is None:
                raise ValueError(f"a {self.kind} token needs topic, ros_type and type_hash")
            parts += [
                mangle(check_name(self.topic)),
                dds_type_name(self.ros_type),
                self.type_hash,
                (self.qos or QoS()).keyexpr(),
            ]
        return "/".join(parts)

    @classmethod
    def parse(cls, key: str) -> Token:
        """Return the Token of a liveliness key expression; raise ValueError when malformed."""
        p = key.split("/")
        if len(p) not in (9, 13) or p[0] != ADMIN_SPACE or p[5] not in KINDS.values():
            raise ValueError(f"{key!r} is not an rmw_zenoh liveliness token")
        try:
            domain, node_id, entity_id = int(p[1]), int(p[3]), int(p[4])
        except ValueError:
            raise ValueError(f"{key!r}: domain, node id and entity id must be integers") from None
        unmangle = lambda s: "" if s == "%" else s.replace("%", "/")  # noqa: E731
        tok = dict(
            domain=domain,
            session=p[2],
            node_id=node_id,
            entity_id=entity_id,
            kind=p[5],
            enclave=unmangle(p[6]),
            namespace=unmangle(p[7]) or "/",
            node=p[8],
        )
        if len(p) == 13:
            tok.update(
                topic=p[9].replace("%", "/"),
                ros_type=ros_type_name(p[10]),
                type_hash=p[11],
                qos=QoS.parse(p[12]),
            )
        elif p[5] != "NN":
            raise ValueError(f"{key!r}: a {p[5]} token needs topic, type, hash and QoS")
        return cls(**tok)


def gid_of(token_key: str) -> bytes:
    """Return a 16-byte GID for the entity with liveliness key ``token_key``.

    rmw_zenoh hashes the token with XXH3-128; a GID only has to be unique and stable per
    entity (receivers use it to tell publishers apart), so BLAKE2b-128 of the same key does.
    """
    return hashlib.blake2b(token_key.encode(), digest_size=GID_SIZE).digest()


@dataclass(frozen=True)
class Attachment:
    """The metadata rmw_zenoh attaches to every sample."""

    sequence_number: int
    """Per-publisher counter, starting at 1."""
    source_timestamp: int
    """Wall-clock publication time in ns since the Unix epoch."""
    source_gid: bytes
    """The publisher's 16-byte GID."""

    def encode(self) -> bytes:
        """Return the 33-byte wire form (rmw_zenoh >= 0.2.4, Humble, Kilted, Rolling)."""
        if len(self.source_gid) != GID_SIZE:
            raise ValueError(f"source_gid must be {GID_SIZE} bytes, got {len(self.source_gid)}")
        head = struct.pack("<qq", self.sequence_number, self.source_timestamp)
        return head + bytes([GID_SIZE]) + bytes(self.source_gid)

    @classmethod
    def decode(cls, data: bytes) -> Attachment:
        """Return the attachment of ``data``, current (33 bytes) or Jazzy 0.2.0-0.2.3 named
        (77 bytes) form; raise ValueError otherwise."""
        data = bytes(data)
        if len(data) == ATTACHMENT_SIZE and data[16] == GID_SIZE:
            seq, ts = struct.unpack_from("<qq", data)
            return cls(seq, ts, data[17:])
        pos = 0
        values: dict[str, object] = {}
        try:
            for name, kind in (
                ("sequence_number", "q"),
                ("source_timestamp", "q"),
                ("source_gid", "b"),
            ):
                n = data[pos]
                if data[pos + 1 : pos + 1 + n].decode() != name:
                    raise ValueError
                pos += 1 + n
                if kind == "q":
                    (values[name],) = struct.unpack_from("<q", data, pos)
                    pos += 8
                else:
                    if data[pos] != GID_SIZE:
                        raise ValueError
                    values[name] = data[pos + 1 : pos + 1 + GID_SIZE]
                    pos += 1 + GID_SIZE
        except (IndexError, ValueError, UnicodeDecodeError, struct.error):
            raise ValueError(
                f"attachment of {len(data)} bytes is neither rmw_zenoh's 33-byte nor its named "
                "77-byte form"
            ) from None
        if pos != len(data):
            raise ValueError(f"attachment has {len(data) - pos} trailing bytes")
        return cls(
            int(values["sequence_number"]),
            int(values["source_timestamp"]),
            bytes(values["source_gid"]),
        )  # type: ignore[arg-type]
