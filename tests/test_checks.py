"""The method's input checks (pdmp._checks) and its one angle-wrap convention (pdmp.wrap_angle).

The scenarios' settings and environment readers use these checks, so their messages share one
style: the field name first, what was expected, what was got.
"""

import math

import numpy as np
import pytest

import pdmp
from pdmp._checks import (
    check_inside,
    check_positive,
    finite_number,
    interval,
    json_number,
    json_vector,
    non_negative_number,
    positive_number,
)


@pytest.mark.parametrize("value", [True, False, "1.0", None, [1.0], math.nan, math.inf, -math.inf])
def test_a_bool_a_string_or_a_non_finite_value_is_not_a_number(value):
    with pytest.raises(ValueError, match=rf"^speed: must be a finite number, got {value!r}$"
                       .replace("[", r"\[").replace("]", r"\]")):
        finite_number(value, "speed")
    for check in (positive_number, non_negative_number, check_positive):
        with pytest.raises(ValueError, match="^speed: must be a finite number"):
            check(value, "speed")


def test_numbers_of_python_and_numpy_are_accepted_as_floats():
    for value in (2, 2.5, np.int64(2), np.float32(2.5), np.float64(2.5)):
        assert isinstance(finite_number(value, "x"), float)
        assert positive_number(value, "x") == float(value)
    assert non_negative_number(0, "x") == 0.0


def test_ranges_name_the_field_and_say_what_was_got():
    with pytest.raises(ValueError, match=r"^radius_m: must be > 0, got 0\.0$"):
        positive_number(0.0, "radius_m")
    with pytest.raises(ValueError, match=r"^margin_m: must be >= 0, got -0\.1$"):
        non_negative_number(-0.1, "margin_m")


def test_intervals_strict_and_not():
    assert interval((0.0, 1.0), "z_m") == (0.0, 1.0)
    assert interval([1, 1], "z_m", strict=False) == (1.0, 1.0)
    with pytest.raises(ValueError, match=r"^z_m: must be \[low, high\] with low < high, got "
                                         r"\[1\.0, 1\.0\]$"):
        interval((1.0, 1.0), "z_m")
    with pytest.raises(ValueError, match=r"^z_m: must be \[low, high\] with low <= high"):
        interval((2.0, 1.0), "z_m", strict=False)
    with pytest.raises(ValueError, match=r"^z_m\[1\]: must be a finite number, got nan$"):
        interval((0.0, math.nan), "z_m")
    for bad in ((1.0,), (0.0, 1.0, 2.0), "ab", 3.0):
        with pytest.raises(ValueError, match=r"^z_m: must be \[low, high\], got "):
            interval(bad, "z_m")


def test_inside_names_both_intervals():
    check_inside((0.0, 1.0), (0.0, 1.0), "family.y_m", "bounds.y_m")
    with pytest.raises(ValueError, match=r"^family.y_m: must lie inside bounds.y_m \[0\.0, 1\.0\], "
                                         r"got \[-0\.5, 1\.0\]$"):
        check_inside((-0.5, 1.0), (0.0, 1.0), "family.y_m", "bounds.y_m")


def test_json_readers_take_only_what_json_gives():
    assert json_number(3, "env.h") == 3.0
    assert json_vector([1, 2.5], 2, "env.c") == json_vector((1, 2.5), 2, "env.c") == (1.0, 2.5)
    for bad in (True, "3", np.int64(3), math.nan):
        with pytest.raises(ValueError, match="^env.h: must be a finite number, got "):
            json_number(bad, "env.h")
    with pytest.raises(ValueError, match=r"^env.c: must be a list of 2 finite numbers, got \[1\]$"):
        json_vector([1], 2, "env.c")
    with pytest.raises(ValueError, match=r"^env.c\[1\]: must be a finite number, got False$"):
        json_vector([1, False], 2, "env.c")


def test_wrap_angle_is_one_convention_half_open_at_plus_pi():
    angles = np.array([-math.pi, math.pi, 3 * math.pi, -3 * math.pi, 0.0, 7.0, -7.0, 1e3])
    wrapped = pdmp.wrap_angle(angles)
    assert np.all(wrapped >= -math.pi) and np.all(wrapped < math.pi)
    assert wrapped[0] == wrapped[1] == -math.pi
    # the formula the scenario and the missions used before they shared this one, bit for bit
    assert np.array_equal(wrapped, (angles + math.pi) % (2.0 * math.pi) - math.pi)
    assert float(pdmp.wrap_angle(7.0)) == (7.0 + math.pi) % (2.0 * math.pi) - math.pi
    assert np.allclose(np.cos(wrapped), np.cos(angles)) and np.allclose(np.sin(wrapped),
                                                                        np.sin(angles))


def test_the_missions_and_the_aerial_features_use_the_method_s_wrap():
    from planner.missions import base

    assert base.wrap_angle is pdmp.wrap_angle


def test_the_stack_side_wrap_has_the_method_s_convention_and_is_exact():
    """bus.frames.wrap_angle (the stack's processes: endpoints, drivers, the ARIA codec) lands in
    the same [-pi, pi) as pdmp.wrap_angle, within round-off of it, and is exact itself."""
    import ast
    from pathlib import Path

    from bus import aria
    from bus.frames import wrap_angle

    rng = np.random.default_rng(3)
    angles = np.concatenate([rng.uniform(-100.0, 100.0, 2000),
                             [-math.pi, math.pi, 3 * math.pi, -3 * math.pi, 0.0, math.tau]])
    wrapped = np.array([wrap_angle(float(angle)) for angle in angles])
    assert np.all(wrapped >= -math.pi) and np.all(wrapped < math.pi)
    assert wrap_angle(math.pi) == wrap_angle(-math.pi) == -math.pi
    assert np.allclose(wrapped, pdmp.wrap_angle(angles), rtol=0.0, atol=1e-12)
    # exact: the remainder is the angle minus a whole number of turns, to the last bit
    turns = np.round((angles - wrapped) / math.tau)
    assert np.allclose(angles - turns * math.tau, wrapped, rtol=0.0, atol=1e-13)
    # the ARIA protocol's (-pi, pi] is the same wrap mirrored
    assert aria._wrap_angle(math.pi) == aria._wrap_angle(-math.pi) == math.pi
    assert all(aria._wrap_angle(float(a)) == w for a, w in zip(angles, wrapped, strict=True)
               if abs(w) != math.pi)
    # and no stack module wraps by hand any more
    root = Path(__file__).resolve().parent.parent
    for package in ("bus", "sim", "drivers", "agents", "stack"):
        for path in (root / package).rglob("*.py"):
            for node in ast.walk(ast.parse(path.read_text())):
                if (isinstance(node, ast.Attribute) and node.attr == "remainder"
                        and path.name != "frames.py"):
                    raise AssertionError(f"{path.relative_to(root)}:{node.lineno} wraps by hand")
