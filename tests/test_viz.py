"""Rerun logging read back with Rerun's own reader (``rerun.chunk.RrdReader``): the world as
simulated (obstacles, every robot's and payload's links with their shapes, lanes), plans and
re-plans, the phase timeline, the scalars, both timelines and the blueprint; and what a user of
``pdmp up`` keeps by default: the ``.rrd``, a Foxglove-readable MCAP and the PNG summary."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import jsonschema
import numpy as np
import pyarrow as pa
import pytest
from mcap.decoder import DecoderFactory
from mcap.reader import make_reader
from rerun.chunk import RrdReader

from bus import schema
from bus.recording import read_recording
from bus.setup import SimSetup
from planner.missions import load_mission
from sim.node import SimSettings, build_world, obstacle_spec
from sim.world_viz import WorldLog, pybullet_link_shapes
from stack.launch import load_stack
from viz import Viz, VizConfig

ROOT = Path(__file__).resolve().parents[1]


def rows(path: Path) -> dict[str, list[dict]]:
    """Every logged row per entity path, sorted by sim time (static rows first), with the
    component columns as Python values and ``sim_time_ns`` / ``wall_time_ns``."""
    entities: dict[str, list[dict]] = {}
    for chunk in RrdReader(path).stream():
        batch = chunk.to_record_batch()
        columns = {name: batch.column(name) for name in batch.schema.names}
        for time_name in ("sim_time", "wall_time"):
            if time_name in columns:
                columns[f"{time_name}_ns"] = columns.pop(time_name).cast(pa.int64())
        values = {name: column.to_pylist() for name, column in columns.items()
                  if ":" in name or name.endswith("_ns")}
        for index in range(batch.num_rows):
            entities.setdefault(chunk.entity_path, []).append(
                {name: column[index] for name, column in values.items()})
    for entity_rows in entities.values():
        entity_rows.sort(key=lambda row: row.get("sim_time_ns") or -1)
    return entities


def blueprint_views(path: Path) -> list[tuple[str, str]]:
    """(view class, display name) of the blueprint's views."""
    reader = RrdReader(path)
    views = []
    for chunk in reader.stream(store=reader.blueprints()[0]):
        batch = chunk.to_record_batch()
        if "ViewBlueprint:class_identifier" in batch.schema.names:
            views.append((batch.column("ViewBlueprint:class_identifier").to_pylist()[0][0],
                          batch.column("ViewBlueprint:display_name").to_pylist()[0][0]))
    return views


def recorded_to(tmp_path: Path, name: str) -> tuple[Viz, Path]:
    config = VizConfig.new_run("save", save_dir=tmp_path)
    return Viz(config, name), tmp_path / f"{name}.rrd"


def test_the_aerial_world_logs_obstacles_bodies_payload_clearances_and_plans(tmp_path):
    stack = load_stack("aerial-transport")
    world = build_world(load_mission(stack.mission, stack.mission_settings).sim_setup(),
                        SimSettings.from_table(stack.sim_settings))
    viz, path = recorded_to(tmp_path, "sim")
    world_log = WorldLog(viz)
    try:
        world.add_obstacle({"name": "pillar", "cylinder": {"center": [0.0, 2.5], "radius": 0.3,
                                                           "z_min": 0.0, "z_max": 2.0}})
        specs = [obstacle_spec(name, obstacle.shape) for name, obstacle in world.obstacles.items()]
        viz.set_time(0.0)
        viz.obstacles(specs)
        for _ in range(3):
            world.step_control(5)
            world_log.log(world, world.sim_time_s)
        viz.set_time(world.sim_time_s)
        viz.obstacles([spec for spec in specs if spec["name"] != "pillar"])  # it went away
        positions = np.column_stack([np.linspace(0, 1, 5), np.zeros(5), np.full(5, 1.5),
                                     np.zeros((5, 3))])
        names = ["x", "y", "z", "yaw", "eta_1", "eta_2"]
        for plan_id in (0, 1):
            viz.plan(schema.Trajectory(0.1 * plan_id, "hexacopter_1", plan_id, "avoid-over",
                                       0.1 * plan_id, 0.01, names, positions + plan_id,
                                       np.zeros((5, 6))), reason="the obstacles changed")
        final = {name: robot.state(world.sim_time_s) for name, robot in world.robots.items()}
        shapes = {name: pybullet_link_shapes(world.client_id, body.body_id)
                  for name, body in {**world.robots, **world.payloads}.items()}
    finally:
        viz.close()
        world.close()
    logged = rows(path)
    wall = logged["/world/obstacles/low_wall"][0]
    assert wall["Boxes3D:half_sizes"] == [[pytest.approx(0.1), pytest.approx(1.8),
                                           pytest.approx(0.45)]]
    pillar = logged["/world/obstacles/pillar"]
    assert pillar[0]["Cylinders3D:lengths"] == [pytest.approx(2.0)]
    assert pillar[0]["Cylinders3D:radii"] == [pytest.approx(0.3)]
    assert pillar[0]["Cylinders3D:centers"] == [[0.0, pytest.approx(2.5), pytest.approx(1.0)]]
    assert pillar[-1].get("Clear:is_recursive") == [False]  # cleared when it went
    # Every link with a visual has its shapes (static) and a transform; the bodies follow the
    # simulated state.
    for name, links in shapes.items():
        kind = "robots" if name in final else "payloads"
        assert len(logged[f"/world/{kind}/{name}/body"]) == 3
        for link in links:
            entity = f"/world/{kind}/{name}/body/{link.name}"
            assert entity in logged, entity
            for part, items in (("boxes", link.boxes), ("cylinders", link.cylinders),
                                ("spheres", link.spheres)):
                assert (f"{entity}/{part}" in logged) == bool(items), (entity, part)
    hexacopter = shapes["hexacopter_1"]
    assert sum(len(link.cylinders) for link in hexacopter) >= 6  # six rotors at least
    body = logged["/world/robots/hexacopter_1/body"][-1]
    np.testing.assert_allclose(body["Transform3D:translation"][0], final["hexacopter_1"].position_m,
                               atol=1e-6)
    assert "/world/payloads/bar/body/base_link/cylinders" in logged
    path_rows = logged["/world/robots/hexacopter_1/path"]
    np.testing.assert_allclose(path_rows[-1]["LineStrips3D:strips"][0][-1],
                               final["hexacopter_1"].position_m, atol=1e-6)
    for name in ("hexacopter_1", "hexacopter_2", "bar"):
        clearances = [row["Scalars:scalars"][0] for row in logged[f"/sim/clearance_m/{name}"]]
        assert len(clearances) == 3 and all(0.0 < value < 10.0 for value in clearances)
    plans = logged["/world/plans/hexacopter_1"]
    assert len(plans) == 2 and plans[1]["LineStrips3D:strips"][0][0] == [1.0, 1.0, 2.5]
    assert logged["/world/replans/hexacopter_1"][-1]["Points3D:positions"] == [[1.0, 1.0, 2.5]]
    [replan] = logged["/planner/replans"]
    assert replan["TextLog:text"] == ["re-plan 1 for hexacopter_1 (avoid-over): the obstacles "
                                      "changed"]
    assert all(row["sim_time_ns"] is not None and row["wall_time_ns"] > 1.6e18
               for row in logged["/sim/clearance_m/bar"])
    [blueprint] = RrdReader(path).blueprints()
    assert blueprint.application_id == "pdmp-stack"


def test_the_cloth_the_hanger_and_the_tracks_lanes(tmp_path):
    world = build_world(SimSetup("hang_dry", (0.0,)), SimSettings())
    world.add_obstacle({"name": "pile", "pile": {"center": [1.0, -0.5], "half_size": [0.3, 0.2],
                                                  "height": 0.4}})
    viz, path = recorded_to(tmp_path, "scene")
    try:
        viz.set_time(0.0)
        viz.obstacles([obstacle_spec(name, o.shape) for name, o in world.obstacles.items()])
        WorldLog(viz).log(world, 0.0)
        cloth = pybullet_link_shapes(world.client_id, world.payloads["cloth"].body_id)
        tracks = load_mission("tracks", load_stack("tracks").mission_settings)
        viz.mission_scene(tracks)
        viz.robot_state("pioneer", 0.0, np.zeros(3))
        viz.robot_state("pioneer", 0.01, np.zeros(3))  # within the period: not logged
        viz.robot_state("pioneer", 0.06, np.array([0.0, 0.1, 0.0]))
    finally:
        viz.close()
        world.close()
    logged = rows(path)
    obstacles = sorted(entity for entity in logged if entity.startswith("/world/obstacles/"))
    [hanger] = [entity for entity in obstacles if "Cylinders3D:lengths" in logged[entity][0]]
    assert len(logged[hanger][0]["Cylinders3D:lengths"]) == 3  # the bar and two posts
    # the pile the cloth lies on: a box on the ground, its top at the pile's height
    pile = logged["/world/obstacles/pile"][0]
    np.testing.assert_allclose(pile["Boxes3D:half_sizes"][0], [0.3, 0.2, 0.2])
    np.testing.assert_allclose(pile["Boxes3D:centers"][0], [1.0, -0.5, 0.2])
    assert obstacles == sorted([hanger, "/world/obstacles/pile"])
    assert len(cloth) >= 5
    for link in cloth:
        assert f"/world/payloads/cloth/body/{link.name}/boxes" in logged
    lanes = sorted(entity for entity in logged if entity.startswith("/world/lanes/"))
    assert lanes == ["/world/lanes/0_U", "/world/lanes/1_P", "/world/lanes/2_S"]
    left, right, centre = logged["/world/lanes/0_U"][0]["LineStrips3D:strips"]
    width = np.linalg.norm(np.array(left[0]) - np.array(right[0]))
    assert width == pytest.approx(0.5)  # twice the lane half-width of configs/tracks.toml
    np.testing.assert_allclose(centre[0][:2], [0.0, 0.0], atol=1e-9)
    clearance = [row["Scalars:scalars"][0] for row in logged["/planner/lane_clearance_m/pioneer"]]
    assert clearance == [pytest.approx(0.25), pytest.approx(0.15)]


def test_a_disabled_viz_logs_nothing():
    viz = Viz.disabled()
    assert not viz.enabled
    viz.obstacles([{"box": {"center": [0, 0, 0], "half_size": [1, 1, 1]}}])
    viz.phase(0, "a", ["a"])
    viz.close()


# ------------------------------------------------------------------ pdmp up, as a user runs it


class JsonDecoderFactory(DecoderFactory):
    def decoder_for(self, message_encoding, schema_record):
        if message_encoding == "json" and schema_record and schema_record.encoding == (
                "jsonschema"):
            return json.loads
        return None


@pytest.fixture(scope="module")
def tracks_run(tmp_path_factory):
    """One ``pdmp up tracks`` with the defaults into OUT, plus ``--record``."""
    folder = tmp_path_factory.mktemp("up")
    record = folder / "run.mcap"
    result = subprocess.run(
        [sys.executable, "-m", "stack.cli", "up", "tracks", "--headless", "--speed", "max",
         "--out", str(folder / "out"), "--record", str(record), "--log-dir",
         str(folder / "logs"), "--json"], capture_output=True, text=True, timeout=300,
        check=False)
    report = json.loads(result.stdout.strip().splitlines()[-1])
    assert result.returncode == 0, (report, result.stderr[-2000:])
    return report, result.stderr, record


@pytest.mark.slow
def test_pdmp_up_keeps_a_rerun_recording_of_the_world_by_default(tracks_run):
    report, stderr, _ = tracks_run
    rrd = Path(report["rerun"])
    assert rrd.is_file() and rrd.parent.name == "out" and rrd.name.startswith("tracks-")
    assert report["rerun_open"] == f"rerun {rrd}" and f"open it with: rerun {rrd}" in stderr
    reader = RrdReader(rrd)
    assert len(reader.recordings()) == 1 and len(reader.blueprints()) == 1  # one merged run
    assert sorted(blueprint_views(rrd)) == [("3D", "World"), ("TextLog", "Phases and events"),
                                            ("TimeSeries", "Clearance [m]"),
                                            ("TimeSeries", "Phase index"),
                                            ("TimeSeries", "Tracking error [m]")]
    logged = rows(rrd)
    for link in ("base_link", "left_wheel", "right_wheel", "arm_link_1"):
        entity = f"/world/robots/pioneer/body/{link}"
        assert entity in logged and any(name.startswith(entity + "/") for name in logged)
    body = logged["/world/robots/pioneer/body"]
    assert len(body) > 100 and len(logged["/world/robots/pioneer/body/left_wheel"]) > 100
    assert sorted(e for e in logged if e.startswith("/world/lanes/")) == [
        "/world/lanes/0_U", "/world/lanes/1_P", "/world/lanes/2_S"]
    assert len(logged["/world/plans/pioneer"]) == 3  # start and two phase switches
    assert len(logged["/planner/replans"]) == 2
    phases = [row["TextLog:text"][0] for row in logged["/planner/phases"]]
    assert [text.split()[2] for text in phases] == report["phases"] == ["U", "P", "S"]
    assert [row["Scalars:scalars"][0] for row in logged["/planner/phase_index"]] == [0, 1, 2]
    switch_s = [row["sim_time_ns"] * 1e-9 for row in logged["/planner/phase_index"]]
    assert switch_s == pytest.approx([c["stamp"] for c in report["phase_changes"]])
    errors = [row["Scalars:scalars"][0] for row in logged["/agents/pioneer/tracking_error_m"]]
    assert len(errors) > 1000
    # the agent's status rounds its maximum to 1e-6 m (it may round down); the log keeps every digit
    assert 0.0 < max(errors) <= report["max_tracking_error_m"]["pioneer"] + 5e-7
    lane = [row["Scalars:scalars"][0] for row in logged["/planner/lane_clearance_m/pioneer"]]
    assert len(lane) > 100 and min(lane) > 0.0  # the robot stayed in its lane
    flown = logged["/world/robots/pioneer/path"][-1]["LineStrips3D:strips"][0]
    assert len(flown) > 400
    assert all(row["wall_time_ns"] > 1.6e18 for row in body)  # both timelines


@pytest.mark.slow
def test_pdmp_up_records_an_mcap_that_plain_json_tools_decode(tracks_run):
    report, stderr, record = tracks_run
    with open(record, "rb") as stream:
        reader = make_reader(stream, decoder_factories=[JsonDecoderFactory()])
        decoded = [(channel.topic, schema_record.name, schema_record.data, message)
                   for schema_record, channel, _, message in reader.iter_decoded_messages()]
    validators = {}
    for _, name, data, message in decoded:
        if name not in validators:
            validators[name] = jsonschema.Draft202012Validator(json.loads(data))
        validators[name].validate(message)
    binary = list(read_recording(record))
    states = [m for t, n, _, m in decoded if t == "pdmp/robot/pioneer/state"]
    assert len(states) == sum(key == "pdmp/robot/pioneer/state" for _, key, _ in binary) > 1000
    first = schema.decode(next(p for _, k, p in binary if k == "pdmp/robot/pioneer/state"))
    assert states[0]["position_m"] == first.position_m.tolist()
    assert [m["phase"] for t, _, _, m in decoded if t == "pdmp/planner/main/phase"] == (
        report["phases"])
    final = [m for t, _, _, m in decoded if t == "pdmp/mission/main/status"][-1]
    assert final["state"] == "succeeded" and final["summary"]["replans"] == report["replans"]
    frames = {m["child_frame_id"] for t, n, _, m in decoded if n == "foxglove.FrameTransform"}
    assert frames == {"pioneer"}
    assert sum(t == "foxglove/robot/pioneer/plan" for t, _, _, _ in decoded) == 3
    assert "MCAP recording" in stderr


@pytest.mark.slow
def test_pdmp_up_writes_the_png_summary_beside_the_rerun_file(tracks_run):
    report, stderr, _ = tracks_run
    png = Path(report["summary_png"])
    assert png == Path(report["rerun"]).with_suffix(".png") and f"run summary {png}" in stderr
    data = png.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 30_000
    width, height = int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")
    assert (width, height) == (1320, 715)  # 12 x 6.5 in at 110 dpi


def test_the_rerun_and_summary_options_of_pdmp_up(tmp_path):
    """``--rerun none`` logs nothing and writes no ``.rrd``; ``save`` names the merged file;
    ``connect`` streams to the URL; ``spawn`` is refused headless; anything else is refused
    with the forms it takes. ``--summary none`` writes no PNG; by default it goes beside the
    ``.rrd``."""
    from stack.commands.up import summary_path, viz_from_args

    default = tmp_path / "out" / "tracks-1.rrd"
    assert viz_from_args(["none"], headless=True, default_output=default) == (None, None)
    assert viz_from_args(None, headless=True) == (None, None)  # no default: no logging
    config, output = viz_from_args(None, headless=True, default_output=default)
    assert output == default and config.mode == "save"
    assert viz_from_args(["save", str(tmp_path / "mine.rrd")], True)[1] == tmp_path / "mine.rrd"
    config, output = viz_from_args(["connect", "rerun+http://127.0.0.1:9876/proxy"], True)
    assert output is None and config.mode == "connect"
    for bad, message in ((["spawn"], "not with --headless"), (["save", "x.png"], "end in .rrd"),
                         (["sideways"], "expected 'save FILE.rrd'")):
        with pytest.raises(ValueError, match=message):
            viz_from_args(bad, headless=True, default_output=default)
    stem = tmp_path / "out" / "tracks-1"
    assert summary_path("none", default, stem) is None
    assert summary_path(None, default, stem) == default.with_suffix(".png")
    assert summary_path(None, None, stem) == stem.with_suffix(".png")
    with pytest.raises(ValueError, match="must end in .png"):
        summary_path("summary.jpg", default, stem)
    assert not (tmp_path / "out").exists()  # deciding writes nothing
