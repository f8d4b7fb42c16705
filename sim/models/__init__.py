"""URDF models of the simulator (a package so that setuptools ships the .urdf files).

Each robot model carries its physical constants in a custom ``<properties .../>`` tag, read by
:mod:`sim.properties`.
"""

from __future__ import annotations

from pathlib import Path

HEXACOPTER_ARM_URDF = "hexacopter_arm.urdf"
PIONEER_ARM_URDF = "pioneer_arm.urdf"
BAR_URDF = "bar.urdf"
CLOTH_URDF = "cloth.urdf"


def model_path(file_name: str) -> Path:
    """Path of a model file shipped in this folder.

    Parameters
    ----------
    file_name : str
        File name, e.g. ``"bar.urdf"``.

    Returns
    -------
    Path
        Absolute path of the file.

    Raises
    ------
    FileNotFoundError
        If there is no such model.
    """
    path = Path(__file__).resolve().parent / file_name
    if not path.is_file():
        raise FileNotFoundError(f"no model named {file_name!r} in {path.parent}")
    return path
