"""Key expressions of bus.keys: build, parse back, reject bad chunks, wildcards."""

import pytest
import zenoh
from hypothesis import given
from hypothesis import strategies as st

from bus import keys

# Identifiers made of characters a key chunk may hold (no / * $ # ?, no outer whitespace).
identifiers = st.text(
    alphabet=st.characters(whitelist_categories=("Ll", "Lu", "Nd"), whitelist_characters="-_.:"),
    min_size=1,
    max_size=20,
)


def test_every_stream_helper_spells_its_documented_key():
    assert keys.clock() == "pdmp/sim/world/clock"
    assert keys.obstacles() == "pdmp/sim/world/obstacles"
    assert keys.robot_state("r1") == "pdmp/robot/r1/state"
    assert keys.robot_trajectory("r1") == "pdmp/robot/r1/trajectory"
    assert keys.robot_command("r1") == "pdmp/robot/r1/command"
    assert keys.robot_heartbeat("r1") == "pdmp/robot/r1/heartbeat"
    assert keys.planner_phase("main") == "pdmp/planner/main/phase"
    assert keys.planner_heartbeat("main") == "pdmp/planner/main/heartbeat"
    assert keys.mission_status("m0") == "pdmp/mission/m0/status"
    assert keys.robot_state("hexa-2", namespace="lab") == "lab/robot/hexa-2/state"


@given(
    namespace=identifiers,
    entity_id=identifiers,
    pair=st.sampled_from([(e, s) for e, streams in keys.STREAMS.items() for s in streams]),
)
def test_parse_key_gives_back_the_built_chunks(namespace, entity_id, pair):
    entity, stream = pair
    key = keys.build_key(entity, entity_id, stream, namespace)
    parts = keys.parse_key(key)
    assert parts == keys.KeyParts(namespace, entity, entity_id, stream)
    assert str(parts) == key
    assert zenoh.KeyExpr(key) is not None  # Zenoh accepts it as a concrete key


@pytest.mark.parametrize(
    ("bad_id", "reason"),
    [
        ("", "must not be empty"),
        ("r/1", "'/'"),
        ("r*", "'*'"),
        ("$r", "'$'"),
        ("r#1", "'#'"),
        ("r?", "'?'"),
        (" r1", "whitespace"),
        (7, "must be a str"),
    ],
)
def test_invalid_id_is_rejected_with_its_reason(bad_id, reason):
    with pytest.raises(ValueError, match="entity_id") as error:
        keys.build_key("robot", bad_id, "state")
    assert reason in str(error.value)
    with pytest.raises(ValueError, match="robot_id|entity_id"):
        keys.robot_state(bad_id)


@pytest.mark.parametrize(
    ("key", "reason"),
    [
        ("pdmp/robot/r1", "4 chunks"),
        ("pdmp/robot/r1/state/extra", "4 chunks"),
        ("pdmp//r1/state", "entity: must not be empty"),
        ("pdmp/drone/r1/state", "entity 'drone' is unknown"),
        ("pdmp/robot/r1/phase", "stream 'phase' is unknown for entity 'robot'"),
        ("pdmp/robot/*/state", "entity_id: must not contain '*'"),
        ("/robot/r1/state", "namespace: must not be empty"),
    ],
)
def test_parse_key_rejects_malformed_keys(key, reason):
    with pytest.raises(ValueError) as error:
        keys.parse_key(key)
    assert reason in str(error.value)


def test_wildcards_match_exactly_their_streams():
    robot_states = keys.wildcard("robot", "state")
    assert robot_states == "pdmp/robot/*/state"
    pattern = zenoh.KeyExpr(robot_states)
    assert pattern.intersects(zenoh.KeyExpr(keys.robot_state("r7")))
    assert not pattern.intersects(zenoh.KeyExpr(keys.robot_command("r7")))
    assert not pattern.intersects(zenoh.KeyExpr(keys.robot_state("r7", namespace="other")))

    assert keys.entity_streams("robot", "r1") == "pdmp/robot/r1/*"
    everything = zenoh.KeyExpr(keys.everything())
    assert str(everything) == "pdmp/**"
    for key in (keys.clock(), keys.robot_trajectory("a"), keys.mission_status("m")):
        assert everything.intersects(zenoh.KeyExpr(key))

    with pytest.raises(ValueError, match="stream 'clock' is unknown for entity 'robot'"):
        keys.wildcard("robot", "clock")
    with pytest.raises(ValueError, match="entity 'rover' is unknown"):
        keys.entity_streams("rover", "r1")
