"""Shared fixtures: every test run gets its own cache directory, never the user's."""

from __future__ import annotations

import os

# Small matrix products thrash OpenBLAS's thread pool on a busy 2-core machine (10x slower
# suites seen); must be set before numpy is first imported.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import matplotlib  # noqa: E402
import pytest  # noqa: E402

matplotlib.use("Agg")


@pytest.fixture(scope="session", autouse=True)
def isolated_cache(tmp_path_factory: pytest.TempPathFactory):
    """Point ``PDMP_CACHE_DIR`` at a fresh directory for the whole session."""
    path = tmp_path_factory.mktemp("pdmp-cache")
    previous = os.environ.get("PDMP_CACHE_DIR")
    os.environ["PDMP_CACHE_DIR"] = str(path)
    yield path
    if previous is None:
        os.environ.pop("PDMP_CACHE_DIR", None)
    else:
        os.environ["PDMP_CACHE_DIR"] = previous
