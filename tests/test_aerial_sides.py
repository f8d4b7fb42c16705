"""Side-classes (``[classes] split_by_unsafe_side``, issue 10): the side a path passes a pillar,
the labels, the config option, the generator's walls, and the classes without the option."""

from __future__ import annotations

import numpy as np
import pytest

from pdmp._config import ConfigError, from_dict
from pdmp._safety import BodyCylinder, Cylinder
from planner.scenarios import load_scenario
from planner.scenarios.aerial.config import AerialConfig
from planner.scenarios.aerial.demos import AVOIDANCE_CASES, split_label
from planner.scenarios.aerial.management import ClassDemonstrator
from planner.scenarios.aerial.sides import (
    base_class,
    direction_of,
    opposite_labels,
    parse_side_label,
    pillar_side,
    side_label,
    side_pillars,
    winding_angle,
)

PILLAR = (-1.5, -1.1)
BODY = BodyCylinder(states=("x_o", "y_o", "z_o", "psi_o"), name="cylinder", center=PILLAR,
                    radius=0.25, axial_range=(-0.05, 2.05),
                    spheres=[((-0.75, 0.0, 0.0), 0.35), ((0.75, 0.0, 0.0), 0.35)],
                    capsules=[((-0.75, 0.0, 0.0), (0.75, 0.0, 0.0), 0.05)])


def path(lateral) -> np.ndarray:
    """A path from (-3, 0, 1) to (3, 0, 1) with ``y = lateral(x)``, as (T, 4)."""
    x = np.linspace(-3.0, 3.0, 601)
    return np.column_stack([x, lateral(x), np.ones_like(x), np.zeros_like(x)])


def test_the_side_a_path_passes_the_pillar():
    straight = path(lambda x: 0.0 * x)  # passes above the pillar: on its left (travel +x)
    assert pillar_side(straight, PILLAR) == "left"
    assert np.degrees(winding_angle(straight, PILLAR)) == pytest.approx(-130.0, abs=0.5)
    below = path(lambda x: np.where(np.abs(x + 1.5) < 1.2,  # dips under it
                                    -2.2 * np.cos(np.pi * (x + 1.5) / 2.4) ** 2, 0.0))
    assert pillar_side(below, PILLAR) == "right"
    assert np.degrees(winding_angle(below, PILLAR)) == pytest.approx(230.0, abs=0.5)
    # the same start and goal: the other side differs by one turn about the axis
    assert winding_angle(below, PILLAR) - winding_angle(straight, PILLAR) \
        == pytest.approx(2.0 * np.pi)
    # a path that wanders laterally beside the pillar, passing close on its left, then far to
    # the right of its axis after it: the lateral offset's sign changes, the side does not
    wander = path(lambda x: np.where(x < -1.5, -0.5, -0.5 - 1.5 * np.sin(np.clip(x + 1.5, 0,
                                                                                   np.pi))))
    assert pillar_side(wander, PILLAR) == "left"
    # the rule is the travel's own: the reversed paths pass on the other side of it
    assert pillar_side(straight[::-1], PILLAR) == "right"
    assert pillar_side(below[::-1], PILLAR) == "left"
    # the 24 designed demonstrations all pass the cylinder on its left (none were made with it)
    scenario = load_scenario("aerial-transport")
    demos = scenario.demonstrations(None, progress=False)
    assert {pillar_side(q, PILLAR) for q in demos.positions} == {"left"}


def test_side_labels():
    assert side_label("right", path(lambda x: 0.0 * x), [("cylinder", PILLAR)]) \
        == "right/cylinder:left"
    assert side_label("right-noyaw", path(lambda x: 0.0 * x), []) == "right-noyaw"
    assert parse_side_label("right-noyaw/cylinder:right") == ("right-noyaw",
                                                             {"cylinder": "right"})
    assert base_class("right-noyaw/cylinder:right") == "right-noyaw"
    assert direction_of("right-noyaw/cylinder:right") == direction_of("right") == "right"
    assert opposite_labels("over/a:left/b:right") == ["over/a:right/b:right",
                                                      "over/a:left/b:left"]
    for bad in ("right/cylinder:up", "right/:left", "right/a:left/a:right"):
        with pytest.raises(ValueError, match="label"):
            parse_side_label(bad)
    centre = Cylinder(states=("x_o", "y_o", "z_o"), name="c", center=(1.0, 2.0), radius=0.6,
                      axial_range=(0.0, 2.0))
    box_like = Cylinder(states=("z_o", "x_o"), center=(1.0, 2.0), radius=0.6)
    assert side_pillars([centre, box_like, BODY]) == [("c", (1.0, 2.0)), ("cylinder", PILLAR)]
    with pytest.raises(ValueError, match="both named 'cylinder'"):
        side_pillars([BODY, BODY])


def test_the_option_is_validated_when_loaded():
    base = {"scenario": "aerial-transport"}
    with pytest.raises(ConfigError, match="field 'classes.split_by_unsafe_side': expected true"):
        from_dict(AerialConfig, base | {"classes": {"split_by_unsafe_side": "yes"}})
    with pytest.raises(ConfigError, match="classes.split_by_unsafe_side: needs a vertical "
                                          "cylinder among \\[safety\\] unsafe_sets"):
        from_dict(AerialConfig, base | {"classes": {"split_by_unsafe_side": True}})
    box = {"type": "box", "states": ["x_o", "y_o"], "lower": [0.0, 0.0], "upper": [1.0, 1.0]}
    with pytest.raises(ConfigError, match="classes.split_by_unsafe_side: needs"):
        from_dict(AerialConfig, base | {"classes": {"split_by_unsafe_side": True},
                                        "safety": {"unsafe_sets": [box]}})
    assert not from_dict(AerialConfig, base).classes.split_by_unsafe_side  # off by default


def test_without_the_option_the_classes_are_unchanged():
    """Every config of the repository but the cylinder-on-bodies one has no side split: the 24
    demonstrations' classes are their directions (or cases) as before, whatever their paths."""
    scenario = load_scenario("aerial-transport")
    assert not scenario.config.classes.split_by_unsafe_side and scenario.side_pillars() == []
    demos = scenario.demonstrations(None, progress=False)
    assert [scenario.class_of(label, q) for label, q in zip(demos.labels, demos.positions,
                                                            strict=True)] \
        == [scenario.class_of(label) for label in demos.labels] \
        == [split_label(label)[0] for label in demos.labels]
    assert sorted(scenario.learn_planner(demos).labels) == ["left", "over", "right"]
    assert sorted(set(demos.labels)) == sorted(AVOIDANCE_CASES)  # by case: the six of Table 3.2


def test_a_side_class_walls_its_own_side():
    """The generator's slab at the pillar closes the other side of it: -y for ``:left``, +y for
    ``:right``, whatever the direction class (without a side, a body set keeps the old rule)."""
    world = load_scenario("aerial-transport").with_cylinder()
    bounds = world.config.bounds

    def slab(label: str):
        (wall,) = ClassDemonstrator(world, label).side_walls([BODY], 0.03, None)
        return wall.lower[1], wall.upper[1]

    below = (bounds.y_m[0] - 1.0, PILLAR[1])
    above = (PILLAR[1], bounds.y_m[1] + 1.0)
    assert slab("right/cylinder:left") == pytest.approx(below)
    assert slab("right/cylinder:right") == pytest.approx(above)
    assert slab("over/cylinder:right") == pytest.approx(above)
    assert slab("right-noyaw/cylinder:left") == pytest.approx(below)
    assert slab("right") == pytest.approx(above)  # the direction's own side, as before
    assert slab("left") == pytest.approx(below)
