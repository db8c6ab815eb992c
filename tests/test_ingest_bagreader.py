"""gesturecli.ingest.bagreader.OneBag against rosbags' AnyReader on the committed sample bags."""

from pathlib import Path

import pytest

from gesturecli.ingest.bagreader import BagError, OneBag, bag_typestore

SAMPLE = Path(__file__).resolve().parent.parent / "sample_data" / "01-cancel-score"
BAGS = ["1-imu", "3-imu.bag", "4-joints.bag", "5-joints", "6-joints.bag"]  # ROS 2 mcap, ROS 1


@pytest.mark.parametrize("name", BAGS)
def test_one_bag_reads_what_anyreader_reads(name):
    from rosbags.highlevel import AnyReader

    path = SAMPLE / name
    bag = OneBag(path)
    try:
        with AnyReader([path]) as ref:
            assert bag.is2 == ref.is2
            assert list(bag.typestore.fielddefs.items()) == list(ref.typestore.fielddefs.items())
            assert [(c.id, c.topic, c.msgtype, c.digest) for c in bag.connections] == \
                [(c.id, c.topic, c.msgtype, c.digest) for c in ref.connections]
            assert (bag.start_time, bag.duration) == (ref.start_time, ref.duration)
            ours = [(c.id, t, bytes(raw)) for c, t, raw in bag.messages()]
            assert ours == [(c.id, t, bytes(raw)) for c, t, raw in ref.messages()]
            some = bag.connections[::3]  # a subset, grouped by owner and merged as AnyReader does
            ours = [(c.id, t, bytes(raw)) for c, t, raw in bag.messages(connections=some)]
            theirs = [(c.id, t, bytes(raw)) for c, t, raw in ref.messages(connections=[
                r for r in ref.connections if r.id in {c.id for c in some}])]
            assert ours == theirs and len(ours) > 100
            conn, _, raw = next(iter(bag.messages(connections=bag.connections[:1])))
            assert repr(bag.deserialize(raw, conn.msgtype)) == repr(ref.deserialize(raw, conn.msgtype))
    finally:
        bag.close()


@pytest.mark.parametrize("name", ["1-imu", "3-imu.bag"])
def test_the_shared_imu_definition_is_parsed_once(monkeypatch, name):
    import rosbags.typesys

    calls = []
    parse = rosbags.typesys.get_types_from_msg

    def counting(text, msgtype):
        calls.append(msgtype)
        return parse(text, msgtype)

    monkeypatch.setattr(rosbags.typesys, "get_types_from_msg", counting)
    bag = OneBag(SAMPLE / name)
    bag.close()
    assert len(bag.connections) == 8 and {c.msgtype for c in bag.connections} == {"sensor_msgs/msg/Imu"}
    assert calls == ["sensor_msgs/msg/Imu"]


def test_a_wrong_digest_is_refused_as_anyreader_refuses_it():
    bag = OneBag(SAMPLE / "4-joints.bag")
    bag.close()
    wrong = [c._replace(digest="0" * 32) for c in bag.connections]
    with pytest.raises(BagError, match=r"Message type 'sensor_msgs/msg/JointState' hash mismatch \w+ != 0{32}"):
        bag_typestore(wrong, is2=False)


def test_a_bag_without_definitions_is_refused():
    from rosbags.interfaces import MessageDefinition, MessageDefinitionFormat

    bag = OneBag(SAMPLE / "4-joints.bag")
    bag.close()
    bare = [c._replace(msgdef=MessageDefinition(MessageDefinitionFormat.NONE, "")) for c in bag.connections]
    with pytest.raises(BagError, match="no type definitions"):
        bag_typestore(bare, is2=False)
    from rosbags.typesys import Stores, get_typestore

    assert bag_typestore([], is2=False).fielddefs == get_typestore(Stores.EMPTY).fielddefs  # no topic: no type
