"""The fallback that learns (planner.scenarios.aerial.online) and the plan that is never flown.

A wall across the whole obstacle region, 2 m high, lies outside everything the Table 3.2
demonstrations show: the learned plan and a search restricted to the regression style fail
there. The online OMPL plan (AORRTC, a tiny budget) then flies, becomes a demonstration, a
background refit writes model version 1 with its provenance, and the same request afterwards
takes the learned path. Without the online fallback nothing is verified: ``pdmp plan`` refuses
to write the trajectory and exits 1.
"""

from __future__ import annotations

import json

import pytest

from pdmp._config import configs_dir
from pdmp._model_io import load_model
from planner.scenarios import load_scenario
from stack.cli import main as pdmp_main

WALL = {"start": [-3.0, 0.0, 1.0, 0.0], "goal": [3.0, 0.0, 1.0, 0.0],
        "obstacles": [{"box": {"center": [0.5, 0.0, 1.0], "half_size": [0.25, 2.0, 1.0]}}]}


def _config(tmp_path, source: str, online: bool) -> str:
    """A config whose search tries the regression style only, without the reversed plan; with
    ``online`` a 0.3 s AORRTC fallback writing its versions under ``tmp_path``, else none."""
    lines = []
    for line in (configs_dir() / source).read_text().splitlines():
        key = line.split("=")[0].strip()
        if line.startswith("[online]") and not online:
            break  # [online] is the last table of the file
        line = {"scales": "scales = [1.0]", "timing_scales": "timing_scales = []",
                "reversed_fallback": "reversed_fallback = false"}.get(key, line)
        if online and key == "model_dir":
            line = f'model_dir = "{tmp_path / "versions"}"'
        if online and key == "budget_s" and lines[-1:] != [] and "[online]" in "".join(lines):
            line = "budget_s = 0.3"
        lines.append(line)
    path = tmp_path / f"wall-{'online' if online else 'offline'}.toml"
    path.write_text("\n".join(lines) + "\n")
    return str(path)


@pytest.fixture(scope="module")
def table_demos():
    return load_scenario("aerial-transport").demonstrations(None, progress=False)


def test_online_plan_becomes_a_demonstration_and_a_model_version(tmp_path, table_demos):
    from ompl import util as ou

    ou.RNG.setSeed(11)
    scenario = load_scenario("aerial-transport",
                             _config(tmp_path, "aerial-transport-active.toml", online=True))
    primitive = scenario.learn_planner(table_demos)
    learner = scenario.online_learner(primitive, demos=table_demos,
                                      model_dir=tmp_path / "versions")
    first = scenario.plan_with(primitive, WALL)
    assert first.method == "online" and first.accepted
    assert scenario.evaluate(WALL, first.positions).success
    learner.wait(120.0)
    assert len(learner.versions) == 1
    version = learner.versions[0]
    assert version.path.exists() and version.path.name.endswith("-v1.npz")
    _, meta = load_model(version.path, scenario.name, scenario.config_hash)
    provenance = meta["extra"]["online"]
    assert provenance["version"] == 1 and provenance["base_model"] == "initial"
    assert provenance["added_env"]["obstacles"] == WALL["obstacles"]
    assert provenance["demos"] == len(table_demos) + 1 and provenance["created_utc"]
    # the same request now takes the learned path of the new model
    again = scenario.plan_with(primitive, WALL)
    assert again.method == "learned" and again.accepted
    assert scenario.evaluate(WALL, again.positions).success


def test_a_plan_that_fails_every_fallback_is_not_written(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("PDMP_CACHE_DIR", str(tmp_path / "cache"))
    config = _config(tmp_path, "aerial-transport.toml", online=False)
    envs = tmp_path / "wall.json"
    envs.write_text(json.dumps([WALL]))
    code = pdmp_main(["plan", "aerial-transport", "--config", config, "--env", str(envs),
                      "--out", str(tmp_path / "plans"), "--json"])
    report = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert code == 1 and report["refused"] == 1
    (row,) = report["plans"]
    assert row["csv"] is None and row["method"] == "none" and row["verified"] is False
    assert not (tmp_path / "plans").exists() or not list((tmp_path / "plans").iterdir())
