"""The generated docs (stack/docs.py): committed = generated, and they follow the stack files."""

from __future__ import annotations

import importlib.util
import shutil
from pathlib import Path

from bus import keys, schema
from bus.stackfile import stack_dir
from stack import docs

ROOT = Path(__file__).resolve().parent.parent


def _architecture_test():
    spec = importlib.util.spec_from_file_location(
        "_test_architecture_for_docs", ROOT / "tests" / "test_architecture.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_committed_docs_are_the_generated_ones():
    stale = docs.check()
    assert not stale, f"{stale} stale: run `python -m stack.docs`"
    assert docs.main(["--check"]) == 0


def test_the_dependency_rule_of_the_docs_is_the_enforced_one():
    architecture = _architecture_test()
    assert docs.DEPENDENCY_RULE == architecture.ALLOWED
    assert docs.DEPENDENCY_RULE_TEXT.strip() in architecture.__doc__


def test_every_stream_has_one_schema_class():
    streams = {stream for entity in keys.STREAMS.values() for stream in entity}
    assert set(keys.KEY_TYPES) == streams
    for name in keys.KEY_TYPES.values():
        assert issubclass(getattr(schema, name), schema.Message)


def test_an_extra_process_in_a_stack_file_shows_up(tmp_path):
    directory = tmp_path / "stack"
    directory.mkdir()
    source = stack_dir() / "tracks.toml"
    shutil.copy(source, directory / "tracks.toml")
    before = docs.generate(directory)
    with open(directory / "tracks.toml", "a") as stream:
        stream.write('\n[[process]]\nid = "agent-scout"\nrole = "agent"\n'
                     'command = ["agent", "--robot", "scout", "--driver", "sim"]\n'
                     'inputs = ["robot/scout/state", "planner/*/heartbeat"]\n'
                     'outputs = ["robot/scout/command"]\n')
    after = docs.generate(directory)
    assert "agent-scout" not in before["architecture.md"] + before["wire.md"]
    assert 'agent_scout["agent-scout<br/>(agent)"]' in after["architecture.md"]
    assert 'planner -->|"planner/main/heartbeat"| agent_scout' in after["architecture.md"]
    # read by the sim's robot/*/command; nobody writes robot/scout/state
    assert "| `robot/scout/command` | `Command` | agent-scout | sim |" in after["wire.md"]
    assert ("| `robot/scout/state` | `RobotState` | (none in this stack) | planner, agent-scout |"
            in after["wire.md"])
    # and the committed docs would then be stale
    docs_dir = tmp_path / "docs"
    docs_dir.mkdir()
    for name, text in before.items():
        (docs_dir / name).write_text(text)
    assert docs.check(docs_dir, directory) == ["architecture.md", "wire.md"]


def test_check_fails_on_a_stale_file(tmp_path):
    docs.write(tmp_path)
    assert docs.check(tmp_path) == []
    (tmp_path / "wire.md").write_text("old\n")
    assert docs.check(tmp_path) == ["wire.md"]
