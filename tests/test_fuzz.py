"""Hostile input never crashes a parser: a few hundred cases per target here, 10,000 in
``bench/fuzz.py`` (targets in :mod:`tests.fuzz_targets`)."""

from __future__ import annotations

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
