"""gesturecli.ingest.bagreader.OneBag and its cache of typestores against rosbags' AnyReader on the sample bags."""

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from gesturecli.ingest.bagreader import BagError, OneBag, bag_typestore, registered_typestore

SAMPLE = Path(__file__).resolve().parent.parent / "sample_data" / "01-cancel-score"
BAGS = ["1-imu", "3-imu.bag", "4-joints.bag", "5-joints", "6-joints.bag"]  # ROS 2 mcap, ROS 1


def _bits(value):
    """A deserialised message as nested tuples: every field, arrays by dtype, shape and bytes, floats by repr."""
    if dataclasses.is_dataclass(value):
        return (type(value).__name__, *(_bits(getattr(value, f.name)) for f in dataclasses.fields(value)))
    if isinstance(value, np.ndarray):
        return (value.dtype.str, value.shape, value.tobytes())
    if isinstance(value, list | tuple):
        return tuple(map(_bits, value))
    return repr(value) if isinstance(value, float) else value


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
            assert _bits(bag.deserialize(raw, conn.msgtype)) == _bits(ref.deserialize(raw, conn.msgtype))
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
    registered_typestore.cache_clear()  # made here, not taken from an earlier test's bag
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


def _opened(path: Path) -> OneBag:
    bag = OneBag(path)
    bag.close()
    return bag


@pytest.mark.parametrize("name", ["1-imu", "3-imu.bag", "5-joints", "6-joints.bag"])
def test_a_later_bag_with_the_same_definitions_reuses_the_typestore(monkeypatch, name):
    import rosbags.typesys

    registered_typestore.cache_clear()
    first = _opened(SAMPLE / name)
    parses = []
    monkeypatch.setattr(rosbags.typesys, "get_types_from_msg", lambda *a: parses.append(a))
    before = registered_typestore.cache_info()
    other = _opened(SAMPLE.parent / "02-stop-clock-foul" / name)  # another recording, same definitions
    after = registered_typestore.cache_info()
    assert [c.msgdef for c in other.connections] == [c.msgdef for c in first.connections]
    assert (after.hits, after.misses) == (before.hits + 1, before.misses) and parses == []
    assert other.typestore is first.typestore


def test_a_definition_one_character_different_gets_its_own_typestore():
    bag = _opened(SAMPLE / "4-joints.bag")
    store = bag_typestore(bag.connections, is2=False)
    conn = bag.connections[0]
    spaced = [conn._replace(msgdef=conn.msgdef._replace(data=conn.msgdef.data + "\n"))]  # parses the same
    misses = registered_typestore.cache_info().misses
    other = bag_typestore(spaced, is2=False)
    assert registered_typestore.cache_info().misses == misses + 1
    assert other is not store and other.fielddefs == store.fielddefs  # its digest still checks
    renamed = [conn._replace(msgdef=conn.msgdef._replace(data=conn.msgdef.data.replace(" effort", " effortt", 1)),
                             digest="")]  # no digest to check: a typestore of its own, with that field
    assert bag_typestore(renamed, is2=False).fielddefs["sensor_msgs/msg/JointState"][1][-1][0] == "effortt"
    assert registered_typestore.cache_info().misses == misses + 2


@pytest.mark.parametrize("name", ["4-joints.bag", "5-joints"])
def test_a_wrong_digest_is_refused_when_the_typestore_is_reused(name):
    bag = _opened(SAMPLE / name)
    hits = registered_typestore.cache_info().hits
    wrong = [c._replace(digest=c.digest[:-1] + ("1" if c.digest[-1] != "1" else "2")) for c in bag.connections]
    with pytest.raises(BagError, match=f"hash mismatch {bag.connections[0].digest} != {wrong[0].digest}"):
        bag_typestore(wrong, is2=bag.is2)
    assert registered_typestore.cache_info().hits == hits + 1  # the typestore was reused: refused all the same


@pytest.mark.parametrize("name", BAGS)
def test_messages_deserialised_through_a_reused_typestore_equal_anyreaders(name):
    from rosbags.highlevel import AnyReader

    _opened(SAMPLE / name)
    path = SAMPLE.parent / "03-time-in" / name
    hits = registered_typestore.cache_info().hits
    bag = OneBag(path)
    try:
        assert registered_typestore.cache_info().hits == hits + 1
        with AnyReader([path]) as ref:
            ours = [_bits(bag.deserialize(raw, c.msgtype)) for c, _, raw in bag.messages()]
            theirs = [_bits(ref.deserialize(raw, c.msgtype)) for c, _, raw in ref.messages()]
    finally:
        bag.close()
    assert ours == theirs and len(ours) > 100


def _demonstration_bits(demo) -> tuple:
    """Every field of a demonstration: arrays by dtype, shape and bytes; every metadata entry."""
    def bits(value):
        return (value.dtype.str, value.shape, value.tobytes()) if isinstance(value, np.ndarray) else value

    return (*(bits(getattr(demo, f.name)) for f in dataclasses.fields(demo) if f.name != "metadata"),
            sorted((k, bits(v)) for k, v in demo.metadata.items()))


def test_the_experiments_bags_ingest_bit_for_bit_as_with_anyreader(monkeypatch):
    """The 50 bags of benchmarks/bench_experiment.py, ingested as it does, one process, the cache
    starting empty: the demonstrations equal those made with rosbags' own AnyReader."""
    import importlib.util

    from rosbags.highlevel import AnyReader

    import gesturecli.ingest.bagreader as bagreader

    spec = importlib.util.spec_from_file_location("bench_experiment", SAMPLE.parent.parent / "benchmarks"
                                                  / "bench_experiment.py")
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    folders = sorted(p for p in SAMPLE.parent.glob("[0-9][0-9]-*") if p.is_dir())
    work = [(paths, opts, f.name) for f in folders for paths, opts in bench._inputs(f) if paths[0].name != "2-xsens"]
    assert len(work) == 50
    registered_typestore.cache_clear()
    ours = [_demonstration_bits(bench.ingest_one(job)) for job in work]
    # one per distinct set of definitions (4-joints.bag and 6-joints.bag share theirs): 46 bags reused one
    assert registered_typestore.cache_info()[:2] == (46, 4)

    opened = []

    class ViaAnyReader(AnyReader):
        def __init__(self, path):
            super().__init__([path])
            self.open()
            opened.append(path)

    monkeypatch.setattr(bagreader, "OneBag", ViaAnyReader)
    assert ours == [_demonstration_bits(bench.ingest_one(job)) for job in work]
    assert len(opened) == 50
