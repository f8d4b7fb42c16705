"""Config validation: errors name the field and the file."""

import json
import tomllib

import pytest

from pdmp._config import ConfigError, config_hash, configs_dir, from_dict, load_toml
from planner.scenarios.hurdle2d import HurdleConfig


def hurdle_dict():
    with (configs_dir() / "hurdle-2d.toml").open("rb") as stream:
        return tomllib.load(stream)


def test_shipped_config_loads_and_hashes_stably():
    config = load_toml(HurdleConfig, configs_dir() / "hurdle-2d.toml")
    assert config.hurdle.x == 2.0
    assert config_hash(config) == config_hash(
        load_toml(HurdleConfig, configs_dir() / "hurdle-2d.toml")
    )


def test_unknown_field_is_named_with_the_file():
    data = hurdle_dict()
    data["hurdle"]["colour"] = "red"
    with pytest.raises(ConfigError, match=r"my\.toml: unknown field 'hurdle\.colour'"):
        from_dict(HurdleConfig, data, "my.toml")


def test_missing_field_is_named():
    data = hurdle_dict()
    del data["demonstrations"]["clearance"]
    with pytest.raises(ConfigError, match="missing field 'demonstrations.clearance'"):
        from_dict(HurdleConfig, data, "my.toml")


def test_wrong_type_and_range_are_named():
    data = hurdle_dict()
    data["demonstrations"]["heights"][1] = "high"
    with pytest.raises(ConfigError, match=r"demonstrations\.heights\[1\]': expected a number"):
        from_dict(HurdleConfig, data, "my.toml")
    data = hurdle_dict()
    data["hurdle"]["half_width"] = -1.0
    with pytest.raises(ConfigError, match="hurdle.half_width: must be > 0"):
        from_dict(HurdleConfig, data, "my.toml")


def test_changed_setting_changes_the_hash():
    a = from_dict(HurdleConfig, hurdle_dict())
    data = hurdle_dict()
    data["primitive"]["n_kernels"] = 40
    assert config_hash(a) != config_hash(from_dict(HurdleConfig, data))


def test_bad_toml_and_missing_file(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("scenario = [")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_toml(HurdleConfig, bad)
    with pytest.raises(ConfigError, match="no such config file"):
        load_toml(HurdleConfig, tmp_path / "none.toml")


def test_bad_numbers_in_user_json_reach_the_check_that_names_the_field(tmp_path, capsys):
    """A 400-digit integer gave TypeError/OverflowError tracebacks; deep nesting a
    RecursionError. Each now ends with exit 2 and a message naming the file or the field."""
    from stack.cli import main

    cases = {
        "huge.json": ('{"height": ' + "9" * 400 + "}", "height"),
        "nan.json": ('{"height": NaN}', "height"),
        "inf.json": ('{"height": 1e999}', "height"),
        "deep.json": ("[" * 200 + "]" * 200, "nested deeper than 64"),
        "broken.json": ('{"height": ', "not valid JSON"),
    }
    for name, (text, reason) in cases.items():
        path = tmp_path / name
        path.write_text(text)
        code = main(["plan", "hurdle-2d", "--env", str(path), "--out", str(tmp_path / "out"),
                     "--json"])
        error = json.loads(capsys.readouterr().out.strip().splitlines()[-1])["error"]
        assert code == 2 and reason in error, (name, error)


def test_absurd_sizes_in_a_config_are_refused_before_any_work():
    from pdmp._config import ConfigError, from_dict
    from planner.scenarios.base import PrimitiveSettings

    with pytest.raises(ConfigError, match="n_steps: need 2 to 100000, got 1000000000"):
        from_dict(PrimitiveSettings, {"n_steps": 1_000_000_000})
    with pytest.raises(ConfigError, match="out of range"):
        from_dict(PrimitiveSettings, {"n_kernels": 10**30})
