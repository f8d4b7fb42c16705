"""Hostile input never crashes a parser: a few hundred cases per target here, 10,000 in
``bench/fuzz.py`` (targets in :mod:`tests.fuzz_targets`)."""

from __future__ import annotations

import re

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tests.fuzz_targets import mutate, targets

TARGETS = {target.name: target for target in targets()}
CASES = 200


def _case(target):
    @settings(max_examples=CASES, deadline=2000, database=None,
              suppress_health_check=list(HealthCheck))
    @given(seed=st.sampled_from(target.seeds),
           flips=st.lists(st.tuples(st.integers(0, 1 << 20), st.integers(0, 255)), max_size=8),
           cut=st.none() | st.integers(0, 1 << 20),
           splice=st.binary(max_size=32), where=st.integers(0, 1 << 20),
           noise=st.booleans(), raw=st.binary(max_size=256))
    def check(seed, flips, cut, splice, where, noise, raw):
        data = raw if noise else mutate(seed, flips, cut, splice, where)
        try:
            target.run(data)
        except target.refusals:
            pass

    return check


@pytest.mark.parametrize("name", sorted(TARGETS))
def test_fuzzed_input_is_accepted_or_refused_clearly(name):
    _case(TARGETS[name])()


def test_the_seeds_themselves_are_accepted():
    for target in TARGETS.values():
        for seed in target.seeds:
            target.run(seed)


# ------------------------------------------------ structured: the router and multi-host fields

_JSON = st.recursive(
    st.none() | st.booleans() | st.integers(-(1 << 40), 1 << 40)
    | st.floats(allow_nan=False, allow_infinity=False) | st.text(max_size=12),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=8), inner,
                                                                max_size=3),
    max_leaves=6)
_ENDPOINTS = st.lists(st.sampled_from(["tcp/127.0.0.1:7447", "tls/10.0.0.1:7447", "tcp/[::]:0",
                                       "tls/[::1]:7447", "udp/1.2.3.4:5", "nonsense", ""]),
                      max_size=3)


def _maybe(**fields):
    return st.fixed_dictionaries({}, optional=fields)


@pytest.fixture(scope="module")
def router_files(tmp_path_factory):
    from tests.fuzz_targets import router_config_seeds

    folder = tmp_path_factory.mktemp("router-fuzz")
    seeds = router_config_seeds(folder)
    tls = seeds[0]["transport"]["link"]["tls"]
    return [tls["root_ca_certificate"], tls["listen_certificate"], tls["listen_private_key"],
            seeds[0]["transport"]["auth"]["usrpwd"]["dictionary_file"],
            str(folder / "missing.pem"), str(folder)]


def test_structured_router_configs_are_checked_or_refused_naming_the_field(router_files):
    from stack.router import check_router_config, config_from_tree

    path = st.sampled_from(router_files) | st.text(max_size=12) | _JSON
    ids = st.sampled_from(["r", "s", "t"]) | _JSON
    rule = _maybe(id=ids, permission=st.sampled_from(["allow", "deny"]) | _JSON,
                  flows=st.lists(st.sampled_from(["ingress", "egress"]), max_size=2) | _JSON,
                  messages=st.lists(st.sampled_from(["put", "declare_subscriber"]), max_size=2),
                  key_exprs=st.lists(st.sampled_from(["pdmp/**", "a/b"]), max_size=2) | _JSON)
    subject = _maybe(id=ids, usernames=st.lists(st.text(max_size=4), max_size=2) | _JSON,
                     cert_common_names=st.lists(st.text(max_size=4), max_size=2))
    policy = _maybe(rules=st.lists(ids, max_size=2) | _JSON,
                    subjects=st.lists(ids, max_size=2) | _JSON)
    # mostly the shapes Zenoh accepts, so that most trees reach the checker's own fields
    mode = st.sampled_from(["router"] * 8 + ["peer", "client"])
    tree = st.fixed_dictionaries({"mode": mode}, optional=dict(
        listen=_maybe(endpoints=_ENDPOINTS | st.dictionaries(
            st.sampled_from(["router", "peer", "client"]), _ENDPOINTS, max_size=2)),
        connect=_maybe(endpoints=_ENDPOINTS, timeout_ms=st.integers(-2, 10)),
        transport=_maybe(
            link=_maybe(tls=_maybe(root_ca_certificate=path, listen_certificate=path,
                                   listen_private_key=path, connect_certificate=path,
                                   connect_private_key=path, enable_mtls=st.booleans() | _JSON)),
            auth=_maybe(usrpwd=_maybe(user=st.text(max_size=6), password=st.text(max_size=6),
                                      dictionary_file=path))),
        access_control=_maybe(enabled=st.booleans() | _JSON,
                              default_permission=st.sampled_from(["allow", "deny"]) | _JSON,
                              rules=st.lists(rule, max_size=3) | _JSON,
                              subjects=st.lists(subject, max_size=3) | _JSON,
                              policies=st.lists(policy, max_size=3) | _JSON))) | _JSON
    named = re.compile(r"fuzzed: (mode|listen/endpoints|transport/link/tls/\w+|"
                       r"transport/auth/usrpwd/dictionary_file|access_control/\w+(\[\d+\]/\w+)?):")

    @settings(max_examples=CASES, deadline=2000, database=None,
              suppress_health_check=list(HealthCheck))
    @given(tree=tree)
    def check(tree):
        try:
            config = config_from_tree(tree, "fuzzed")
        except ValueError as error:  # Zenoh's own refusal, cleaned
            assert str(error).startswith("fuzzed: ") and " at /" not in str(error)
            return
        try:
            check_router_config(config, "fuzzed")
        except ValueError as error:
            assert named.match(str(error)), str(error)

    check()


_HOST_NAMES = st.sampled_from(["hub", "ground", "control", "uav1", "uav2", "moon"]) | st.text(
    max_size=8)
_VALUES = (st.booleans() | st.integers(-5, 70000) | st.text(max_size=12)
           | st.lists(st.integers(0, 9) | st.text(max_size=4), max_size=3))


def test_structured_multihost_fields_load_or_are_refused_naming_the_field(tmp_path):
    from bus.stackfile import load_stack
    from tests.fuzz_targets import (
        multihost_block,
        multihost_stack_parts,
        multihost_stack_text,
        toml_value,
    )

    head, _, pieces, lines = multihost_stack_parts()
    address = (st.ip_addresses().map(str)
               | st.sampled_from(["hub.lan", "10.231.0.1", "-bad-", "1.2.3", "::1"]) | _VALUES)
    hosts = st.dictionaries(_HOST_NAMES, _maybe(address=address, port=_VALUES), max_size=6)
    routers = st.none() | _maybe(hosts=st.lists(_HOST_NAMES, max_size=3) | _VALUES,
                                 port=st.integers(-1, 70000) | _VALUES,
                                 protocol=st.sampled_from(["tls", "tcp", "udp"]) | _VALUES,
                                 extra=_VALUES)
    placements = st.lists(st.none() | _HOST_NAMES | _VALUES, min_size=0, max_size=5)

    @settings(max_examples=CASES, deadline=2000, database=None,
              suppress_health_check=list(HealthCheck))
    @given(hosts=hosts, routers=routers, placements=placements)
    def check(hosts, routers, placements):
        placed = [b"" if value is None else f"host = {toml_value(value)}".encode()
                  for value in placements]
        path = tmp_path / "fuzzed.toml"
        path.write_bytes(multihost_stack_text(head, pieces, multihost_block(hosts, routers),
                                              placed))
        try:
            load_stack(path)
        except ValueError as error:
            message = str(error)
            assert any(field in message for field in (
                "hosts", "routers", ".host:", "not valid TOML", "needs exactly one")), message

    check()
