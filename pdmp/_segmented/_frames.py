"""Phase frames (thesis 5.4): the frame anchored at a segment's first state in
which a phase is learned and planned, so a phase learned once runs from wherever the previous one
ended (:class:`FrameRule`; the identity by default).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from pdmp._checks import as_vector

__all__ = [
    "WorldFrame",
    "PlanarFrame",
    "TranslationFrame",
    "FrameRule",
]


# ---------------------------------------------------------------------------------- frames
class WorldFrame:
    """The identity phase frame: phases are learned and planned in world coordinates."""

    def positions_to_local(self, positions: np.ndarray) -> np.ndarray:
        """World positions in the phase frame: a copy (the identity).

        Parameters
        ----------
        positions : np.ndarray, shape (..., N)
            States in world coordinates.

        Returns
        -------
        np.ndarray, shape (..., N)
            The same in phase-frame coordinates (a new array).
        """
        return np.asarray(positions, dtype=float).copy()

    def positions_to_world(self, positions: np.ndarray) -> np.ndarray:
        """Phase-frame positions in the world: a copy (the identity).

        Parameters
        ----------
        positions : np.ndarray, shape (..., N)
            States in phase-frame coordinates.

        Returns
        -------
        np.ndarray, shape (..., N)
            The same in world coordinates (a new array).
        """
        return np.asarray(positions, dtype=float).copy()

    def velocities_to_local(self, velocities: np.ndarray) -> np.ndarray:
        """World velocities in the phase frame: a copy (the identity).

        Parameters
        ----------
        velocities : np.ndarray, shape (..., N)
            Velocities in world coordinates [unit/s].

        Returns
        -------
        np.ndarray, shape (..., N)
            The same in phase-frame coordinates (a new array).
        """
        return np.asarray(velocities, dtype=float).copy()

    def velocities_to_world(self, velocities: np.ndarray) -> np.ndarray:
        """Phase-frame velocities in the world: a copy (the identity).

        Parameters
        ----------
        velocities : np.ndarray, shape (..., N)
            Velocities in phase-frame coordinates [unit/s].

        Returns
        -------
        np.ndarray, shape (..., N)
            The same in world coordinates (a new array).
        """
        return np.asarray(velocities, dtype=float).copy()


class PlanarFrame:
    """A planar pose frame anchored at a state: translate by ``(x0, y0)``, rotate by ``theta0``.

    For a state with planar position ``(x, y)`` at indices ``x_index, y_index`` and heading
    ``theta`` (rad) at ``heading_index`` (other variables pass through unchanged)::

        [x_l, y_l] = R(-theta0) [x - x0, y - y0],   theta_l = theta - theta0
        [xd_l, yd_l] = R(-theta0) [xd, yd],          thetad_l = thetad

    Parameters
    ----------
    anchor : np.ndarray, shape (N,)
        The world state whose pose ``(x0, y0, theta0)`` becomes the origin of the frame.
    x_index : int
        Index of ``x`` [m] in the state.
    y_index : int
        Index of ``y`` [m].
    heading_index : int
        Index of the heading ``theta`` [rad] (not wrapped here).

    Raises
    ------
    ValueError
        If ``anchor`` is not a finite vector or an index lies outside it.
    """

    def __init__(self, anchor: np.ndarray, x_index: int = 0, y_index: int = 1,
                 heading_index: int = 2) -> None:
        anchor = as_vector(anchor, "anchor")
        for value, label in ((x_index, "x_index"), (y_index, "y_index"),
                             (heading_index, "heading_index")):
            if not 0 <= value < anchor.shape[0]:
                raise ValueError(f"{label}: {value} outside a state of {anchor.shape[0]} variables")
        self.x_index, self.y_index, self.heading_index = x_index, y_index, heading_index
        self.origin = anchor[[x_index, y_index]].copy()
        self.heading = float(anchor[heading_index])
        cos, sin = math.cos(self.heading), math.sin(self.heading)
        self._to_world = np.array([[cos, -sin], [sin, cos]])

    def _rotate(self, values: np.ndarray, matrix: np.ndarray) -> np.ndarray:
        out = np.array(values, dtype=float, copy=True)
        flat = out.reshape(-1, out.shape[-1])
        xy = flat[:, [self.x_index, self.y_index]] @ matrix.T
        flat[:, self.x_index], flat[:, self.y_index] = xy[:, 0], xy[:, 1]
        return out

    def positions_to_local(self, positions: np.ndarray) -> np.ndarray:
        """World states in the frame: ``(x, y)`` shifted and turned, ``theta`` less ``theta0``.

        Parameters
        ----------
        positions : np.ndarray, shape (..., N)
            States in world coordinates.

        Returns
        -------
        np.ndarray, shape (..., N)
            The same in phase-frame coordinates (a new array).
        """
        out = np.array(positions, dtype=float, copy=True)
        flat = out.reshape(-1, out.shape[-1])
        flat[:, self.x_index] -= self.origin[0]
        flat[:, self.y_index] -= self.origin[1]
        flat[:, self.heading_index] -= self.heading
        return self._rotate(out, self._to_world.T)

    def positions_to_world(self, positions: np.ndarray) -> np.ndarray:
        """Frame states in the world: the inverse of :meth:`positions_to_local`.

        Parameters
        ----------
        positions : np.ndarray, shape (..., N)
            States in phase-frame coordinates.

        Returns
        -------
        np.ndarray, shape (..., N)
            The same in world coordinates (a new array).
        """
        out = self._rotate(positions, self._to_world)
        flat = out.reshape(-1, out.shape[-1])
        flat[:, self.x_index] += self.origin[0]
        flat[:, self.y_index] += self.origin[1]
        flat[:, self.heading_index] += self.heading
        return out

    def velocities_to_local(self, velocities: np.ndarray) -> np.ndarray:
        """World velocities in the frame: ``(xd, yd)`` turned by ``-theta0``, the rest unchanged.

        Parameters
        ----------
        velocities : np.ndarray, shape (..., N)
            Velocities in world coordinates [unit/s].

        Returns
        -------
        np.ndarray, shape (..., N)
            The same in phase-frame coordinates (a new array).
        """
        return self._rotate(velocities, self._to_world.T)

    def velocities_to_world(self, velocities: np.ndarray) -> np.ndarray:
        """Frame velocities in the world: ``(xd, yd)`` turned by ``theta0``, the rest unchanged.

        Parameters
        ----------
        velocities : np.ndarray, shape (..., N)
            Velocities in phase-frame coordinates [unit/s].

        Returns
        -------
        np.ndarray, shape (..., N)
            The same in world coordinates (a new array).
        """
        return self._rotate(velocities, self._to_world)


class TranslationFrame:
    """A frame translated to the centroid of several planar positions of an anchor state.

    For a state holding R planar positions ``(x_r, y_r)`` at the index pairs ``xy_pairs`` (a team
    of R robots), the origin is their mean ``o = mean_r anchor[(x_r, y_r)]`` and every pair moves
    by it, ``(x_r, y_r)_l = (x_r, y_r) - o``; headings, joints and velocities are unchanged (the
    team keeps the world's orientation, so a phase learned once runs wherever the team stands).

    Parameters
    ----------
    anchor : np.ndarray, shape (N,)
        The world state whose position centroid becomes the origin.
    xy_pairs : sequence of R (int, int)
        The indices ``(x_index, y_index)`` of each planar position [m] in the state.

    Raises
    ------
    ValueError
        If ``anchor`` is not a finite vector, or ``xy_pairs`` is empty or an index lies outside
        the state.
    """

    def __init__(self, anchor: np.ndarray, xy_pairs: Sequence[Sequence[int]]) -> None:
        anchor = as_vector(anchor, "anchor")
        pairs = np.asarray(xy_pairs, dtype=int).reshape(-1, 2)
        if pairs.size == 0 or pairs.min() < 0 or pairs.max() >= anchor.shape[0]:
            raise ValueError(f"xy_pairs: {pairs.tolist()} outside a state of "
                             f"{anchor.shape[0]} variables")
        self.x_indices, self.y_indices = pairs[:, 0], pairs[:, 1]
        self.origin = np.array([anchor[self.x_indices].mean(), anchor[self.y_indices].mean()])

    def _shift(self, positions: np.ndarray, sign: float) -> np.ndarray:
        out = np.array(positions, dtype=float, copy=True)
        flat = out.reshape(-1, out.shape[-1])
        flat[:, self.x_indices] += sign * self.origin[0]
        flat[:, self.y_indices] += sign * self.origin[1]
        return out

    def positions_to_local(self, positions: np.ndarray) -> np.ndarray:
        """World states in the frame: every ``(x_r, y_r)`` less the centroid.

        Parameters
        ----------
        positions : np.ndarray, shape (..., N)
            States in world coordinates.

        Returns
        -------
        np.ndarray, shape (..., N)
            The same in phase-frame coordinates (a new array).
        """
        return self._shift(positions, -1.0)

    def positions_to_world(self, positions: np.ndarray) -> np.ndarray:
        """Frame states in the world: every ``(x_r, y_r)`` plus the centroid.

        Parameters
        ----------
        positions : np.ndarray, shape (..., N)
            States in phase-frame coordinates.

        Returns
        -------
        np.ndarray, shape (..., N)
            The same in world coordinates (a new array).
        """
        return self._shift(positions, 1.0)

    def velocities_to_local(self, velocities: np.ndarray) -> np.ndarray:
        """World velocities in the frame: a copy (a translation leaves them unchanged).

        Parameters
        ----------
        velocities : np.ndarray, shape (..., N)
            Velocities in world coordinates [unit/s].

        Returns
        -------
        np.ndarray, shape (..., N)
            The same in phase-frame coordinates (a new array).
        """
        return np.asarray(velocities, dtype=float).copy()

    def velocities_to_world(self, velocities: np.ndarray) -> np.ndarray:
        """Frame velocities in the world: a copy (a translation leaves them unchanged).

        Parameters
        ----------
        velocities : np.ndarray, shape (..., N)
            Velocities in phase-frame coordinates [unit/s].

        Returns
        -------
        np.ndarray, shape (..., N)
            The same in world coordinates (a new array).
        """
        return np.asarray(velocities, dtype=float).copy()


@dataclass(frozen=True)
class FrameRule:
    """Which frame a phase is learned and planned in.

    Attributes
    ----------
    kind : str
        ``"world"``: the identity (phases keep world coordinates; an arm in a fixed workcell).
        ``"planar"``: a :class:`PlanarFrame` anchored at the phase's start pose, so a phase
        learned once runs from wherever the previous one ended (a vehicle's course, recombined).
        ``"translation"``: a :class:`TranslationFrame` at the centroid of the ``xy_pairs``
        positions of the phase's start state (a team of robots moving along a fixed mission
        axis).
    x_index : int
        Index of ``x`` in the state (``"planar"``).
    y_index : int
        Index of ``y`` (``"planar"``).
    heading_index : int
        Index of the heading (``"planar"``).
    xy_pairs : tuple of (int, int)
        Index pairs of the planar positions (``"translation"``, at least one).

    Raises
    ------
    ValueError
        If ``kind`` is unknown or a translation frame has no pair.
    """

    kind: str = "world"
    x_index: int = 0
    y_index: int = 1
    heading_index: int = 2
    xy_pairs: tuple[tuple[int, int], ...] = ()

    def __post_init__(self) -> None:
        if self.kind not in ("world", "planar", "translation"):
            raise ValueError(f"frame: expected 'world' or 'planar' (or 'translation' with "
                             f"xy_pairs), got {self.kind!r}")
        object.__setattr__(self, "xy_pairs",
                           tuple((int(x), int(y)) for x, y in self.xy_pairs))
        if self.kind == "translation" and not self.xy_pairs:
            raise ValueError("xy_pairs: a translation frame needs at least one (x, y) pair")

    def at(self, anchor: np.ndarray) -> WorldFrame | PlanarFrame | TranslationFrame:
        """The frame anchored at a world state.

        Parameters
        ----------
        anchor : np.ndarray, shape (N,)
            The phase's start state in world coordinates.

        Returns
        -------
        WorldFrame or PlanarFrame or TranslationFrame
            The frame of ``kind``.

        Raises
        ------
        ValueError
            As :class:`PlanarFrame` or :class:`TranslationFrame`.
        """
        if self.kind == "world":
            return WorldFrame()
        if self.kind == "translation":
            return TranslationFrame(anchor, self.xy_pairs)
        return PlanarFrame(anchor, self.x_index, self.y_index, self.heading_index)
