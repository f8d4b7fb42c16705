"""Model files: one ``.npz`` holding every array plus JSON metadata.

Layout: a NumPy ``.npz`` (zip) archive with

* ``meta`` — UTF-8 JSON as a uint8 array: ``format`` (``"pdmp-model"``), ``format_version``,
  ``scenario``, ``config_hash`` (SHA-256 of the validated config that made the model),
  ``state_names``, ``env_param_names``, ``mapping`` kind, ``arrays_sha256`` (hash of every array's
  name, dtype, shape and bytes), ``created_utc`` and free-form ``extra``.
* ``pdmp.*``, ``style_map.*``, ``duration_map.*`` — the arrays of each part.

A :class:`pdmp._classified.ClassifiedPrimitive` (one primitive per homotopy class) is stored the
same way with every part of class ``i`` under the prefix ``class<i>.`` (``class0.pdmp.*`` ...) and
``meta["classified"]`` (``labels``, ``decision``, ``scaled_dims``, ``scales``,
``settle_fraction``, ``timing_dims``, ``timing_scales``); loading such a file
returns a ClassifiedPrimitive.

Files are written to a temporary sibling and renamed into place, so a crash never leaves a
half-written model. Loading checks the format name and version, the array hash (a truncated or
corrupted file is refused), and optionally that the model belongs to the expected scenario and
config.
"""

from __future__ import annotations

import hashlib
import json
import zipfile
import zlib
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from pdmp._classified import ClassifiedPrimitive
from pdmp._files import finish_interrupted_writes, save_npz_atomically
from pdmp._mapping import GPRMapping
from pdmp._parametric import PDMP
from pdmp._primitive import GeneralizedPrimitive

__all__ = [
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "ModelFileError",
    "arrays_hash",
    "read_checked",
    "save_model",
    "load_model",
]

FORMAT_NAME = "pdmp-model"
FORMAT_VERSION = 1


class ModelFileError(ValueError):
    """A model file that cannot be used: wrong format, version, scenario, config or corrupted."""


def _mapping_arrays(mapping: object) -> tuple[str, dict[str, np.ndarray]]:
    if isinstance(mapping, GPRMapping):
        return "gpr", mapping.to_arrays()
    raise ModelFileError(
        f"only GPR mappings are saved to model files, not {type(mapping).__name__}"
    )


def arrays_hash(arrays: dict[str, np.ndarray]) -> str:
    """SHA-256 over every array's name, dtype, shape and bytes, in name order.

    Parameters
    ----------
    arrays : dict of str to np.ndarray
        The arrays of a model file (without ``meta``).

    Returns
    -------
    str
        The hex digest (``meta["arrays_sha256"]``).
    """
    digest = hashlib.sha256()
    for name in sorted(arrays):
        array = np.ascontiguousarray(arrays[name])
        digest.update(f"{name}|{array.dtype.str}|{array.shape}|".encode())
        digest.update(array.tobytes())
    return digest.hexdigest()


def _primitive_arrays(primitive: GeneralizedPrimitive, prefix: str = "") -> dict[str, np.ndarray]:
    """The named arrays of one primitive, each name prefixed by ``prefix``."""
    arrays: dict[str, np.ndarray] = {}
    for name, value in primitive.pdmp.to_arrays().items():
        arrays[f"{prefix}pdmp.{name}"] = value
    _, style_arrays = _mapping_arrays(primitive.style_mapping)
    for name, value in style_arrays.items():
        arrays[f"{prefix}style_map.{name}"] = value
    if primitive.duration_mapping is not None:
        for name, value in _mapping_arrays(primitive.duration_mapping)[1].items():
            arrays[f"{prefix}duration_map.{name}"] = value
    arrays[f"{prefix}primitive.env_params_train"] = primitive.env_params_train
    arrays[f"{prefix}primitive.grid"] = np.array([primitive.duration_s, primitive.n_steps],
                                                 dtype=float)
    return arrays


def save_model(
    path: str | Path,
    primitive: GeneralizedPrimitive | ClassifiedPrimitive,
    scenario: str,
    config_hash: str,
    state_names: list[str],
    env_param_names: list[str],
    extra: dict[str, Any] | None = None,
) -> Path:
    """Write ``primitive`` (one, or one per class) to ``path`` atomically.

    Parameters
    ----------
    path : str or Path
        The ``.npz`` file to write.
    primitive : GeneralizedPrimitive or ClassifiedPrimitive
        The learned model; its mappings must be GPRs.
    scenario : str
        The scenario's name, checked on load.
    config_hash : str
        Hash of the configuration the model was learned from (:func:`pdmp.config_hash`),
        checked on load.
    state_names : list of str
        The N state variables, in order.
    env_param_names : list of str
        The k environment parameters, in order.
    extra : dict of str to Any, optional
        More JSON-able metadata, kept under ``meta["extra"]``.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    ModelFileError
        If a mapping is not a :class:`GPRMapping`.
    FileWriteError
        If the file cannot be written.
    """
    arrays = model_arrays(primitive, scenario, config_hash, state_names, env_param_names, extra)
    return save_npz_atomically(Path(path), arrays)


def model_arrays(
    primitive: GeneralizedPrimitive | ClassifiedPrimitive,
    scenario: str,
    config_hash: str,
    state_names: list[str],
    env_param_names: list[str],
    extra: dict[str, Any] | None = None,
) -> dict[str, np.ndarray]:
    """The arrays of a model file (``meta`` included), for :func:`save_model` or a group write
    (:func:`pdmp._files.write_together`: a model and its demonstrations as one unit)."""
    classified = None
    if isinstance(primitive, ClassifiedPrimitive):
        arrays = {}
        for index, member in enumerate(primitive.primitives.values()):
            arrays.update(_primitive_arrays(member, f"class{index}."))
        kind = _mapping_arrays(next(iter(primitive.primitives.values())).style_mapping)[0]
        classified = {
            "labels": list(primitive.labels),
            "decision": primitive.decision,
            "scaled_dims": list(primitive.scaled_dims),
            "scales": [float(a) for a in primitive.scales],
            "settle_fraction": primitive.settle_fraction,
            "timing_dims": list(primitive.timing_dims),
            "timing_scales": [float(b) for b in primitive.timing_scales],
        }
    else:
        arrays = _primitive_arrays(primitive)
        kind = _mapping_arrays(primitive.style_mapping)[0]
    meta = {
        "format": FORMAT_NAME,
        "format_version": FORMAT_VERSION,
        "scenario": scenario,
        "config_hash": config_hash,
        "state_names": list(state_names),
        "env_param_names": list(env_param_names),
        "mapping": kind,
        "arrays_sha256": arrays_hash(arrays),
        "created_utc": datetime.now(UTC).isoformat(timespec="seconds"),
        "extra": extra or {},
    }
    if classified is not None:
        meta["classified"] = classified
    arrays["meta"] = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
    return arrays


def read_checked(
    path: Path,
    format_name: str,
    format_version: int,
    scenario: str | None = None,
    config_hash: str | None = None,
    error: type[ModelFileError] = ModelFileError,
) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """Read an archive written like :func:`save_model` and check its header.

    Parameters
    ----------
    path : Path
        The archive (an interrupted group write is finished first).
    format_name : str
        The ``meta["format"]`` it must have.
    format_version : int
        The ``meta["format_version"]`` it must have.
    scenario : str, optional
        The scenario it must have been made for (None: any).
    config_hash : str, optional
        The configuration hash it must carry (None: any).
    error : type of ModelFileError
        The exception class to raise.

    Returns
    -------
    meta : dict of str to Any
        The metadata.
    arrays : dict of str to np.ndarray
        The arrays, without ``meta``.

    Raises
    ------
    ModelFileError
        (``error``) For a missing, truncated or corrupted file, another format or version, an
        array checksum mismatch, or (when given) another scenario or config hash.
    """
    path = Path(path)
    finish_interrupted_writes(path)  # a model written with its demonstrations, cut by a crash
    if not path.exists():
        raise error(f"{path}: no such model file")
    try:
        with np.load(path, allow_pickle=False) as archive:
            arrays = {name: archive[name] for name in archive.files}
    except (zipfile.BadZipFile, OSError, ValueError, EOFError, KeyError, RuntimeError,
            NotImplementedError, zlib.error, MemoryError) as failure:
        # zipfile reports a flipped flag bit as "encrypted" (RuntimeError), an unknown
        # compression method as NotImplementedError, a bad deflate stream as zlib.error
        raise error(
            f"{path}: not a readable model file (truncated or corrupted: {failure})"
        ) from None
    if "meta" not in arrays:
        raise error(f"{path}: no metadata; not a pdmp-stack model file")
    try:
        meta = json.loads(arrays.pop("meta").tobytes().decode())
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError) as failure:
        raise error(f"{path}: corrupted metadata ({failure})") from None
    if not isinstance(meta, dict):
        raise error(f"{path}: corrupted metadata (a JSON {type(meta).__name__}, not an object)")
    if meta.get("format") != format_name:
        raise error(f"{path}: format {meta.get('format')!r} is not {format_name!r}")
    if meta.get("format_version") != format_version:
        raise error(
            f"{path}: format version {meta.get('format_version')!r}, this build reads version "
            f"{format_version}; re-run `pdmp learn`"
        )
    if arrays_hash(arrays) != meta.get("arrays_sha256"):
        raise error(f"{path}: array checksum mismatch; the file is corrupted")
    if scenario is not None and meta.get("scenario") != scenario:
        raise error(f"{path}: model of scenario {meta.get('scenario')!r}, not {scenario!r}")
    if config_hash is not None and meta.get("config_hash") != config_hash:
        raise error(
            f"{path}: model was learned with another configuration (hash "
            f"{str(meta.get('config_hash'))[:12]}, current {config_hash[:12]}); re-run `pdmp learn`"
        )
    return meta, arrays


def load_model(
    path: str | Path, scenario: str | None = None, config_hash: str | None = None
) -> tuple[GeneralizedPrimitive | ClassifiedPrimitive, dict[str, Any]]:
    """Read a model file: the primitive (or the per-class primitives) and its metadata.

    Parameters
    ----------
    path : str or Path
        The model file.
    scenario : str, optional
        The scenario it must have been learned for (None: any).
    config_hash : str, optional
        The configuration hash it must carry (None: any).

    Returns
    -------
    primitive : GeneralizedPrimitive or ClassifiedPrimitive
        A ClassifiedPrimitive when ``meta["classified"]`` is present.
    meta : dict of str to Any
        The file's metadata (module docstring).

    Raises
    ------
    ModelFileError
        For another format or version, a corrupted, truncated or incomplete file, or (when
        given) a different ``scenario`` or ``config_hash``.
    """
    path = Path(path)
    meta, arrays = read_checked(path, FORMAT_NAME, FORMAT_VERSION, scenario, config_hash)

    def part(prefix: str) -> dict[str, np.ndarray]:
        return {k[len(prefix) + 1:]: v for k, v in arrays.items() if k.startswith(prefix + ".")}

    def primitive_at(prefix: str) -> GeneralizedPrimitive:
        pdmp = PDMP.from_arrays(part(prefix + "pdmp"))
        style_mapping = GPRMapping.from_arrays(part(prefix + "style_map"))
        duration_part = part(prefix + "duration_map")
        duration_mapping = GPRMapping.from_arrays(duration_part) if duration_part else None
        grid = arrays[prefix + "primitive.grid"]
        if style_mapping.alpha_.shape[1] != pdmp.n_styles:
            raise ModelFileError(f"{path}: mapping outputs do not match the PDMP's style length")
        return GeneralizedPrimitive(
            pdmp, style_mapping, arrays[prefix + "primitive.env_params_train"], float(grid[0]),
            int(grid[1]), duration_mapping,
        )

    try:
        classified = meta.get("classified")
        if classified is None:
            return primitive_at(""), meta
        members = {str(label): primitive_at(f"class{index}.")
                   for index, label in enumerate(classified["labels"])}
        return ClassifiedPrimitive(members, classified["decision"], classified["scaled_dims"],
                                   classified["scales"], classified["settle_fraction"],
                                   classified["timing_dims"], classified["timing_scales"]), meta
    except (KeyError, ValueError, IndexError, TypeError) as error:
        if isinstance(error, ModelFileError):
            raise
        raise ModelFileError(f"{path}: incomplete model ({error})") from None
