"""Nothing lost, nothing clobbered: the one writer every file of the project goes through."""

from __future__ import annotations

import errno
import json
import os
from pathlib import Path

import numpy as np
import pytest

from pdmp._files import (
    FileWriteError,
    finish_interrupted_writes,
    write_atomically,
    write_text_atomically,
    write_together,
)


def _no_temporaries(folder: Path) -> bool:
    return not [p for p in folder.iterdir() if p.name.endswith(".tmp")]


def test_writes_replace_a_regular_file_and_keep_it_readable(tmp_path):
    target = tmp_path / "sub" / "model.npz"
    write_text_atomically(target, "one")
    write_text_atomically(target, "two")
    assert target.read_text() == "two"
    assert oct(target.stat().st_mode & 0o777) == "0o644"
    assert _no_temporaries(target.parent)


@pytest.mark.parametrize("kind", ["fifo", "symlink", "directory"])
def test_non_regular_targets_are_refused_and_left_alone(tmp_path, kind):
    target = tmp_path / "target"
    if kind == "fifo":
        os.mkfifo(target)
    elif kind == "symlink":
        (tmp_path / "real").write_text("keep me")
        target.symlink_to(tmp_path / "real")
    else:
        target.mkdir()
    with pytest.raises(FileWriteError, match="refusing to write .*target"):
        write_text_atomically(target, "x")
    assert target.is_symlink() if kind == "symlink" else True
    if kind == "fifo":
        assert not target.is_file() and target.exists()
    if kind == "symlink":
        assert (tmp_path / "real").read_text() == "keep me"
    assert _no_temporaries(tmp_path)


def test_the_null_device_is_refused():
    with pytest.raises(FileWriteError, match="it is a device"):
        write_text_atomically(Path(os.devnull), "x")
    assert not Path(os.devnull).is_file()


def test_a_full_disk_keeps_the_previous_file_and_says_so(tmp_path):
    target = tmp_path / "plans.csv"
    write_text_atomically(target, "t,x\n0,1\n")

    def fill_the_disk(stream):
        stream.write(b"t,x\n0,")
        raise OSError(errno.ENOSPC, "No space left on device")

    with pytest.raises(FileWriteError, match="the disk is full; the previous file is kept"):
        write_atomically(target, fill_the_disk)
    assert target.read_text() == "t,x\n0,1\n"
    assert _no_temporaries(tmp_path)


def test_a_model_and_its_demonstrations_are_written_as_one_unit(tmp_path):
    model, demos = tmp_path / "m.npz", tmp_path / "m.demos.npz"
    write_together({model: lambda s: s.write(b"model-1"), demos: lambda s: s.write(b"demos-1")})
    assert (model.read_bytes(), demos.read_bytes()) == (b"model-1", b"demos-1")

    def broken(stream):
        raise OSError(errno.ENOSPC, "No space left on device")

    with pytest.raises(FileWriteError):  # the second write fails: neither file changes
        write_together({model: lambda s: s.write(b"model-2"), demos: broken})
    assert (model.read_bytes(), demos.read_bytes()) == (b"model-1", b"demos-1")
    assert _no_temporaries(tmp_path)


def test_a_crash_between_the_renames_is_completed_by_the_next_reader(tmp_path, monkeypatch):
    model, demos = tmp_path / "m.npz", tmp_path / "m.demos.npz"
    write_together({model: lambda s: s.write(b"model-1"), demos: lambda s: s.write(b"demos-1")})
    real_replace = os.replace
    calls = []

    def crash_after_first(source, destination):
        calls.append(destination)
        if len(calls) == 3:  # the journal, the model, then this: the demonstrations
            raise KeyboardInterrupt  # stands in for SIGKILL between the two renames
        real_replace(source, destination)

    monkeypatch.setattr(os, "replace", crash_after_first)
    with pytest.raises(KeyboardInterrupt):
        write_together({model: lambda s: s.write(b"model-2"),
                        demos: lambda s: s.write(b"demos-2")})
    monkeypatch.setattr(os, "replace", real_replace)
    assert model.read_bytes() == b"model-2" and demos.read_bytes() == b"demos-1"  # mixed
    assert finish_interrupted_writes(model)
    assert (model.read_bytes(), demos.read_bytes()) == (b"model-2", b"demos-2")
    assert not finish_interrupted_writes(model)  # nothing left to do


def test_loading_a_model_completes_an_interrupted_group_write(tmp_path):
    from pdmp._model_io import read_checked

    model = tmp_path / "m.npz"
    journal = tmp_path / ".m.npz.commit.json"
    staged = tmp_path / ".m.npz.staged.tmp"
    with open(staged, "wb") as stream:
        np.savez(stream, meta=np.frombuffer(json.dumps({"format": "x"}).encode(), dtype=np.uint8))
    journal.write_text(json.dumps({"renames": [[str(staged), str(model)]]}))
    with pytest.raises(Exception, match="format|model"):  # another format: but it was renamed
        read_checked(model, "pdmp-stack-model", 1)
    assert model.exists() and not journal.exists()


def test_a_model_whose_meta_is_a_list_is_a_clear_error(tmp_path):
    from pdmp._model_io import ModelFileError, read_checked

    model = tmp_path / "list.npz"
    np.savez(model, meta=np.frombuffer(b"[1, 2]", dtype=np.uint8))
    with pytest.raises(ModelFileError, match="a JSON list, not an object"):
        read_checked(model, "pdmp-stack-model", 1)


def test_a_plot_path_without_suffix_reports_the_file_written(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from planner.plotting import save_figure

    figure = plt.figure()
    written = save_figure(figure, tmp_path / "myplot")
    plt.close(figure)
    assert written == tmp_path / "myplot.png" and written.read_bytes()[:4] == b"\x89PNG"
    assert not (tmp_path / "myplot").exists()
