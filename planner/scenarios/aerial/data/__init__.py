"""Committed demonstration cache of the aerial-transport scenario (see ``..demos``); a package so
that the ``*.npz``/``*.json`` package-data globs include it."""
