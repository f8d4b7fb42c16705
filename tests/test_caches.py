"""Run-time caches go under the cache directory, never into the source package (issue 11).

The package's ``data/`` folders hold shipped, read-only sets (``planner/scenarios/aerial/data``:
the committed demonstration, active and managed-demonstration files). Every cache writer runs
here with ``PDMP_CACHE_DIR`` at a fresh folder; the package must gain no file and no shipped
file may change, and a writer pointed at the package is refused.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from pdmp._safety import Cylinder as SafetyCylinder
from planner.scenarios import load_scenario
from planner.scenarios.aerial.demos import (
    committed_cache_dir,
    load_demonstrations,
    save_demonstrations,
    save_managed_demo,
)
from planner.scenarios.aerial.management import ClassDemonstrator
from planner.scenarios.demo_cache import PACKAGE_DIR, default_cache_dir, writable_cache_path


def package_files() -> dict[str, tuple[int, int]]:
    """Every file of the package (bytecode aside) -> (size, mtime in ns)."""
    files = {}
    for path in PACKAGE_DIR.rglob("*"):
        if path.is_file() and "__pycache__" not in path.parts:
            stat = path.stat()
            files[str(path.relative_to(PACKAGE_DIR))] = (stat.st_size, stat.st_mtime_ns)
    return files


def assert_unchanged(before: dict[str, tuple[int, int]]) -> None:
    after = package_files()
    added = sorted(set(after) - set(before))
    assert not added, f"written into the package: {added}"
    data = [name for name in before if "/data/" in f"/{name}"]
    changed = sorted(name for name in data if after.get(name) != before[name])
    assert not changed, f"shipped data changed: {changed}"


@pytest.fixture
def cache(tmp_path, monkeypatch) -> Path:
    folder = tmp_path / "cache"
    monkeypatch.setenv("PDMP_CACHE_DIR", str(folder))
    assert default_cache_dir() == folder
    return folder


@pytest.fixture(scope="module")
def world():
    return load_scenario("aerial-transport").with_cylinder()


def blocked_demonstration(world, write_dir: Path):
    """Ask a class demonstrator writing to ``write_dir`` for a demonstration behind an unsafe set
    around the start: the generator's world is invalid before OMPL runs, so its failure (cached
    too) is written at once. Returns the demonstrator and the raised error."""
    env = world.demonstrations(None, progress=False).envs[0]
    demonstrator = ClassDemonstrator(world, "right", [committed_cache_dir()], write_dir)
    unsafe = [SafetyCylinder(states=("x_o", "y_o", "z_o"), center=(-3.0, 0.0), radius=0.5,
                             axial_range=(0.0, 2.0))]
    with pytest.raises((RuntimeError, ValueError)) as raised:
        demonstrator.make_demonstration(env, unsafe)
    return demonstrator, raised.value


def test_the_package_is_no_cache_target(cache):
    assert writable_cache_path(cache) == cache
    for target in (committed_cache_dir(), PACKAGE_DIR, PACKAGE_DIR / "scenarios" / "x"):
        with pytest.raises(ValueError, match="never into the package"):
            writable_cache_path(target)


def test_tracks_demonstrations_are_cached_under_the_cache_dir(cache):
    before = package_files()
    scenario = load_scenario("tracks")
    scenario.demonstrations(default_cache_dir(), progress=False)
    assert [p.name[:12] for p in cache.iterdir()] == ["demos-tracks"]
    assert_unchanged(before)


def test_managed_demonstrations_are_cached_under_the_cache_dir(cache, world):
    """``pdmp safety`` hands the management loop ``write_dir=default_cache_dir()``."""
    before = package_files()
    demonstrator, error = blocked_demonstration(world, default_cache_dir())
    assert isinstance(error, RuntimeError) and "envelope" in str(error)
    written = sorted(p.name for p in cache.iterdir())
    assert len(written) == 1 and written[0].startswith("aerial-transport-managed-")
    assert written == sorted(demonstrator.used_files)
    assert_unchanged(before)


def test_no_writer_targets_the_shipped_data(cache, world):
    before = package_files()
    _, error = blocked_demonstration(world, committed_cache_dir())
    assert isinstance(error, ValueError) and "never into the package" in str(error)
    with pytest.raises(ValueError, match="never into the package"):
        save_managed_demo(committed_cache_dir(), "0" * 64, {}, "", None, None, "refused")
    settings = world.settings
    demos = load_demonstrations(settings, committed_cache_dir())
    assert demos is not None  # the shipped set the suite relies on
    with pytest.raises(ValueError, match="never into the package"):
        save_demonstrations(demos, settings, committed_cache_dir())
    assert not cache.exists() or not any(cache.iterdir())
    assert_unchanged(before)


def test_a_case_class_accepts_every_path_of_its_direction(tmp_path, monkeypatch, world):
    """By case, the generator for ``over-yaw`` at an environment whose start and goal yaw barely
    differ finds an ``over-noyaw`` path: the walls steer the direction, not the turn, so the
    case class takes it (it was refused, and the cylinder case by case could not converge);
    another direction is still refused."""
    import planner.scenarios.aerial.management as module

    demos = world.demonstrations(None, progress=False)
    index = demos.labels.index("over-noyaw")
    path = {"times": demos.times[index], "states": demos.positions[index]}
    monkeypatch.setattr(module, "plan_demonstration", lambda world_json, settings: path)
    env = demos.envs[index]
    _, states = ClassDemonstrator(world, "over-yaw", [], tmp_path).make_demonstration(env)
    assert states is path["states"]
    with pytest.raises(RuntimeError, match="passes over-noyaw, not left-yaw"):
        ClassDemonstrator(world, "left-yaw", [], tmp_path).make_demonstration(env)


def test_a_stricter_clearance_asks_the_aerial_generator_for_another_world(world):
    """The management loop's stricter try sets the set's own ``clearance``: the generator's
    cylinder widens by it and the request is a new one (it was the same world and cache key,
    so the try repeated the one before it)."""
    env = world.demonstrations(None, progress=False).envs[0]
    demonstrator = ClassDemonstrator(world, "right", [], None, plan_missing=False)
    unsafe = SafetyCylinder(states=("x_o", "y_o", "z_o"), center=(-1.5, -1.1), radius=0.6,
                            axial_range=(0.0, 2.0))
    base = world.config.safety.generator_clearance
    worlds = {factor: demonstrator._world(env, [unsafe if factor is None else
                                                dataclasses.replace(unsafe,
                                                                    clearance=factor * base)],
                                          None) for factor in (None, 1.0, 2.0)}
    radii = {factor: [o["cylinder"]["radius"] for o in value["obstacles"] if "cylinder" in o]
             for factor, value in worlds.items()}
    assert radii[None] == radii[1.0]  # the default clearance is the generator's own
    assert radii[2.0][-1] == pytest.approx(radii[None][-1] + base)  # (the set's, last)
    keys = {factor: demonstrator._key(value) for factor, value in worlds.items()}
    assert keys[None] == keys[1.0] != keys[2.0]
