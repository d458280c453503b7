"""rmw_zenoh naming: key expressions, liveliness tokens, QoS strings and attachments against
the examples of ros2/rmw_zenoh's docs/design.md, and type hashes against Jazzy's."""

from __future__ import annotations

import pytest

from testbed.app.bridge import keys, messages

STRING_HASH = "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18"
ADD_TWO_INTS_HASH = "RIHS01_e118de6bf5eeb66a2491b5bda11202e7b68f198d6f67922cf30364858239c81a"

# Verbatim from docs/design.md ("Graph Cache" examples, demo_nodes_cpp).
DOC_LISTENER_NODE = "@ros2_lv/2/aac3178e146ba6f1fc6e6a4085e77f21/0/0/NN/%/%/listener"
DOC_LISTENER_SUB = (
    "@ros2_lv/2/aac3178e146ba6f1fc6e6a4085e77f21/0/10/MS/%/%/listener/%chatter/"
    f"std_msgs::msg::dds_::String_/{STRING_HASH}/::,10:,:,:,,"
)
DOC_TALKER_PUB = (
    "@ros2_lv/2/8b20917502ee955ac4476e0266340d5c/0/10/MP/%/%/talker/%chatter/"
    f"std_msgs::msg::dds_::String_/{STRING_HASH}/::,7:,:,:,,"
)
DOC_SERVICE = (
    "@ros2_lv/2/f9980ee0495eaafb3e38f0d19e2eae12/0/10/SS/%/%/add_two_ints_server/"
    f"%add_two_ints/example_interfaces::srv::dds_::AddTwoInts_/{ADD_TWO_INTS_HASH}/::,10:,:,:,,"
)

# Type hashes as ROS 2 Jazzy prints them (``ros2 topic info -v``, rmw_zenoh keys).
JAZZY_HASHES = {
    "std_msgs/msg/String": STRING_HASH,
    "geometry_msgs/msg/Twist": (
        "RIHS01_9c45bf16fe0983d80e3cfe750d6835843d265a9a6c46bd2e609fcddde6fb8d2a"
    ),
    "geometry_msgs/msg/TwistStamped": (
        "RIHS01_5f0fcd4f81d5d06ad9b4c4c63e3ea51b82d6ae4d0558f1d475229b1121db6f64"
    ),
    "geometry_msgs/msg/TransformStamped": (
        "RIHS01_0a241f87d04668d94099cbb5ba11691d5ad32c2f29682e4eb5653424bd275206"
    ),
}


@pytest.mark.parametrize("ros_type", sorted(JAZZY_HASHES))
def test_type_hash_matches_jazzy(ros_type: str) -> None:
    assert messages.type_hash(ros_type) == JAZZY_HASHES[ros_type]


def test_every_bridge_type_has_an_rihs01_hash() -> None:
    for t in messages.ALL_TYPES:
        h = messages.type_hash(t)
        assert h.startswith("RIHS01_") and len(h) == 7 + 64, t


def test_data_keys_match_the_design_doc() -> None:
    h = messages.type_hash("std_msgs/msg/String")
    assert keys.topic_key(0, "/chatter", "std_msgs/msg/String", h) == (
        f"0/chatter/std_msgs::msg::dds_::String_/{STRING_HASH}"
    )
    assert keys.topic_key(0, "/robot1/chatter", "std_msgs/msg/String", h) == (
        f"0/robot1/chatter/std_msgs::msg::dds_::String_/{STRING_HASH}"
    )
    assert keys.topic_key(2, "/add_two_ints", "example_interfaces/srv/AddTwoInts", "X") == (
        "2/add_two_ints/example_interfaces::srv::dds_::AddTwoInts_/X"
    )
    assert keys.topic_wildcard(0, "/robot0/cmd_vel") == "0/robot0/cmd_vel/*/*"


def test_tokens_match_the_design_doc() -> None:
    node = keys.Token(2, "aac3178e146ba6f1fc6e6a4085e77f21", 0, 0, "NN", "/", "listener")
    assert node.keyexpr() == DOC_LISTENER_NODE
    sub = keys.Token(
        2,
        "aac3178e146ba6f1fc6e6a4085e77f21",
        0,
        10,
        "MS",
        "/",
        "listener",
        topic="/chatter",
        ros_type="std_msgs/msg/String",
        type_hash=STRING_HASH,
        qos=keys.QoS(depth=10),
    )
    assert sub.keyexpr() == DOC_LISTENER_SUB
    pub = keys.Token.parse(DOC_TALKER_PUB)
    assert (pub.kind, pub.node, pub.topic, pub.qos.depth) == ("MP", "talker", "/chatter", 7)
    assert pub.keyexpr() == DOC_TALKER_PUB
    for doc in (DOC_LISTENER_NODE, DOC_LISTENER_SUB, DOC_SERVICE):
        assert keys.Token.parse(doc).keyexpr() == doc
    srv = keys.Token.parse(DOC_SERVICE)
    assert srv.ros_type == "example_interfaces/srv/AddTwoInts"


def test_namespaced_token_mangles_slashes() -> None:
    tok = keys.Token(
        0,
        "ab" * 16,
        3,
        7,
        "MP",
        "/robot0",
        "fourcnet_sim",
        topic="/robot0/scan",
        ros_type="sensor_msgs/msg/LaserScan",
        type_hash="H",
        qos=keys.QoS(depth=5),
    )
    key = tok.keyexpr()
    assert key == (
        f"@ros2_lv/0/{'ab' * 16}/3/7/MP/%/%robot0/fourcnet_sim/%robot0%scan/"
        "sensor_msgs::msg::dds_::LaserScan_/H/::,5:,:,:,,"
    )
    back = keys.Token.parse(key)
    assert (back.namespace, back.topic, back.ros_type) == (
        "/robot0",
        "/robot0/scan",
        "sensor_msgs/msg/LaserScan",
    )


def test_qos_strings() -> None:
    assert keys.QoS(depth=10).keyexpr() == "::,10:,:,:,,"
    assert keys.QoS(reliability="best_effort", depth=1).keyexpr() == "2::,1:,:,:,,"
    assert keys.QoS(durability="transient_local", depth=1).keyexpr() == ":1:,1:,:,:,,"
    assert keys.QoS(depth=42).keyexpr() == "::,:,:,:,,"
    assert keys.QoS(history="keep_all").keyexpr() == "::2,10:,:,:,,"
    for q in (keys.QoS(), keys.QoS("best_effort", "transient_local", "keep_all", 3)):
        assert keys.QoS.parse(q.keyexpr()) == q
    with pytest.raises(ValueError, match="not an rmw_zenoh QoS"):
        keys.QoS.parse("9::,1:,:,:,,")


def test_names_and_types_are_checked() -> None:
    assert keys.join_name("/robot0", "scan") == "/robot0/scan"
    assert keys.join_name("/", "clock") == "/clock"
    assert keys.dds_type_name("nav_msgs/msg/Odometry") == "nav_msgs::msg::dds_::Odometry_"
    assert keys.ros_type_name("nav_msgs::msg::dds_::Odometry_") == "nav_msgs/msg/Odometry"
    for bad in ("scan", "/robot0//scan", "/robot0/scan/", "/0robot"):
        with pytest.raises(ValueError, match="fully qualified ROS 2 name"):
            keys.check_name(bad)
    with pytest.raises(ValueError, match="interface name"):
        keys.dds_type_name("LaserScan")
    with pytest.raises(ValueError, match="liveliness token"):
        keys.Token.parse("@ros2_lv/0/abc/0/0/XX/%/%/n")


def test_attachment_is_zenoh_ext_serialization() -> None:
    from zenoh.ext import Int64, z_serialize

    gid = bytes(range(16))
    att = keys.Attachment(7, 1_700_000_000_123_456_789, gid)
    wire = att.encode()
    assert len(wire) == keys.ATTACHMENT_SIZE == 33
    # zenoh-ext's serializer (the one zenoh-cpp's ext::Serializer mirrors) writes the same.
    assert wire == z_serialize((Int64(7), Int64(1_700_000_000_123_456_789), gid)).to_bytes()
    assert keys.Attachment.decode(wire) == att
    legacy = (
        z_serialize(
            ("sequence_number", Int64(7), "source_timestamp", Int64(1_700_000_000_123_456_789))
        ).to_bytes()
        + z_serialize(("source_gid", gid)).to_bytes()
    )
    assert len(legacy) == 77
    assert keys.Attachment.decode(legacy) == att
    for bad in (b"", wire[:-1], wire + b"\x00", b"x" * 77):
        with pytest.raises(ValueError, match="attachment"):
            keys.Attachment.decode(bad)


def test_gid_is_16_bytes_and_stable() -> None:
    a, b = keys.gid_of(DOC_TALKER_PUB), keys.gid_of(DOC_LISTENER_SUB)
    assert len(a) == 16 and a == keys.gid_of(DOC_TALKER_PUB) and a != b
