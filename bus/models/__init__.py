"""URDF models of the simulator (a package so that setuptools ships the .urdf files).

Each robot model carries its physical constants in a custom ``<properties .../>`` tag, read by
:mod:`bus.properties`.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
import xml.etree.ElementTree as ElementTree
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


def mounted_arm_model(file_name: str, joint_name: str, offset_y_m: float) -> Path:
    """A copy of a robot model with one joint's origin moved by ``offset_y_m`` along its parent's
    y axis (an arm mounted off the middle of its plate, thesis 2.3.2), written once to the
    temporary folder.

    The copy differs from the shipped file only in that origin, so every other dimension keeps
    its single source; its name holds the offset and a digest of the source, so a changed model
    is never served stale.

    Raises
    ------
    FileNotFoundError, ValueError
        No such model, or no such joint in it.
    """
    source = model_path(file_name)
    text = source.read_bytes()
    if offset_y_m == 0.0:
        return source
    root = ElementTree.fromstring(text)
    joint = next((j for j in root.iter("joint") if j.attrib.get("name") == joint_name), None)
    if joint is None:
        raise ValueError(f"{file_name}: no joint {joint_name!r}")
    origin = joint.find("origin")
    if origin is None:
        origin = ElementTree.SubElement(joint, "origin")
    xyz = [float(v) for v in origin.attrib.get("xyz", "0 0 0").split()]
    xyz[1] += float(offset_y_m)
    origin.set("xyz", " ".join(f"{v:.9g}" for v in xyz))
    digest = hashlib.sha256(text + f"{joint_name}:{offset_y_m!r}".encode()).hexdigest()[:16]
    folder = Path(tempfile.gettempdir()) / "pdmp-stack-models"
    folder.mkdir(parents=True, exist_ok=True)
    target = folder / f"{source.stem}-{joint_name}-{digest}.urdf"
    if not target.exists():
        handle, temporary = tempfile.mkstemp(dir=folder, suffix=".urdf")
        with os.fdopen(handle, "wb") as stream:
            stream.write(ElementTree.tostring(root))
        os.replace(temporary, target)
    return target
