"""Safety criterion in style space (thesis 4.1, eq. 4.6): which style vectors
make the motion unsafe, and by how much a safe one may change.

Exact safety of a style vector
------------------------------
With the closed form of :mod:`pdmp._rollout` the projected state at step ``t`` is affine in the
style vector ``s`` (L,):

.. math::

    z_t(s) = \\Theta \\bar q_t = A_t s + b_t, \\qquad A_t = \\Theta \\Phi_t \\; (m \\times L),
    \\quad b_t = \\Theta \\Psi_t(q_0, g)

(``Theta`` picks the projected positions and velocities). The motion of ``s`` is unsafe exactly
when ``z_t(s)`` lies in a set for some sampled step ``t`` of the closed form (the primitive's output
grid, the samples a robot receives): :meth:`SafetyCriterion.evaluate` computes all ``z_t`` of
many styles with one matrix product per set and tests membership, naming the unsafe steps.

The unsafe region in style space is the union over ``t`` of the preimages
``{s : A_t s + b_t in U}``. For a convex ``U`` (ball inside, box, cylinder, half-space) each
preimage is convex; bounds are a union of half-spaces, so their preimages are unions of half-spaces.
A ball's outside is not convex and is handled exactly as it stands (below), not approximated.

The margin of each step is solved exactly by :mod:`pdmp._safety._solvers`
(:func:`preimage_distance` is the one-step problem).

Speed: ``Phi`` is block diagonal (variable n depends on its own styles only); the positions and
velocities any set needs are computed once per block of styles by one dense product and shared by
the sets; signed distances and the secular iterations work on per-coordinate arrays. The margin is
solved only for styles that are safe (an unsafe style's margin is 0). Per step a cheap lower bound
(the distance to the tangent half-space of the ball at its point nearest ``z0``; ``gap /
sigma_max`` for a ball's outside; one violated face of a box) orders the steps; they are solved
exactly in rounds of growing size in that order, and after each round every step whose bound is
not below the best exact distance so far is dropped; it cannot hold the minimum. For half-spaces
and bounds the bound is the exact distance itself. All of it is vectorized over styles and steps.

Body sets and the yaw: exact at the samples, conservative in the margin
-----------------------------------------------------------------------
A :class:`pdmp._safety._sets.BodyCylinder` (e.g. the aerial envelope: both vehicle spheres and
the bar's capsule at the planned yaw) is decided on the body's parts, whose positions
``p = q + R_z(psi) o`` are not affine in the style (``cos psi``, ``sin psi``). The criterion does
not linearize them. Its pose rows ``(x, y, z, psi)_t = A_t s + b_t`` are affine, computed exactly;
at each sampled step each part is placed at that pose with its actual yaw and its exact signed
distance to the cylinder is taken. So the *decision* (safe / unsafe) is exact at every sampled
step of the closed form, with the yaw as it is, for every style (no tolerance, no linearized
yaw). Only the *margin* (the style-space distance to the unsafe region) is not exact: a
Lipschitz lower bound (:class:`pdmp._safety._solvers._PreparedBody`), conservative: it never
exceeds the true margin. What the criterion does not see is the motion between two samples and
the environments off the checked sample; the set's inflation beyond the real obstacle (the
aerial cylinder case decides on the cylinder + 10 cm) is the margin for both, and
``bench/aerial_cylinder.py`` checks the outcome on held-out environments with the envelope
verifier's certified bound over the whole flown horizon (no collision hides between samples).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from pdmp._checks import as_matrix, as_vector
from pdmp._rollout import ClosedForm
from pdmp._safety._sets import UnsafeSet, resolve_states
from pdmp._safety._solvers import _Prepared

if TYPE_CHECKING:
    from pdmp._primitive import GeneralizedPrimitive

__all__ = [
    "SafetyResult",
    "StyleSafety",
    "StyleMargin",
    "SafetyCriterion",
    "PrimitiveSafety",
    "preimage_distance",
    "trajectory_signed_distances",
]

#: criteria a :class:`PrimitiveSafety` keeps (one per duration; the oldest are dropped beyond)
_MAX_CACHED_CRITERIA = 64


def preimage_distance(unsafe_set: UnsafeSet, jac: np.ndarray,
                      offset: np.ndarray) -> tuple[float, np.ndarray]:
    """The one-step problem: least ``||Delta||`` with ``offset + jac Delta`` in ``unsafe_set``.

    Parameters
    ----------
    unsafe_set : UnsafeSet
        The set, over m projected coordinates.
    jac : np.ndarray, shape (m, L)
        ``A_t = Theta Phi_t``, how the set's coordinates move with the style.
    offset : np.ndarray, shape (m,)
        ``z0 = A_t s0 + b_t``, the coordinates of the current style's motion.

    Returns
    -------
    distance : float
        0 if ``offset`` is already inside, inf if no style reaches the set at this step (style
        space, Euclidean).
    delta : np.ndarray, shape (L,)
        The change of style that reaches it (zeros when the distance is 0 or inf).

    Raises
    ------
    ValueError
        If ``offset`` is not a finite vector of length m or ``jac`` is not (m, L).
    """
    jac = np.asarray(jac, dtype=float)
    offset = as_vector(offset, "offset", unsafe_set.dims)
    if jac.ndim != 2 or jac.shape[0] != unsafe_set.dims:
        raise ValueError(f"jac: expected shape ({unsafe_set.dims}, L), got {jac.shape}")
    prepared = unsafe_set._prepare(jac[None])
    distance = float(prepared.distances(offset[None], np.array([0]))[0])
    delta = prepared.delta(offset, 0) if np.isfinite(distance) else np.zeros(jac.shape[1])
    return distance, delta


# ----------------------------------------------------------------------------- the criterion
@dataclass(frozen=True)
class SafetyResult:
    """Safety of B style vectors against S unsafe sets.

    Attributes
    ----------
    safe : np.ndarray of bool, shape (B,)
        No sampled step in any set.
    unsafe_step_count : np.ndarray of int, shape (B, S)
        Steps inside each set.
    first_unsafe_step : np.ndarray of int, shape (B, S)
        First step inside each set, -1 if none.
    signed_distance : np.ndarray, shape (B, S)
        Least signed distance to each set over the steps (< 0: depth inside), in the set's units
        (m, m/s, rad).
    margin : np.ndarray, shape (B,), or None
        Smallest change of the style (Euclidean, in style space) that makes the motion unsafe; 0
        for unsafe styles, inf if no set is reachable; None when not computed.
    margin_set : np.ndarray of int, shape (B,), or None
        Set of the margin (for an unsafe style: the first set it enters; -1 if no set is
        reachable); None when not computed.
    margin_step : np.ndarray of int, shape (B,), or None
        Step of the margin (for an unsafe style: its first unsafe step in that set); None when
        not computed.
    """

    safe: np.ndarray
    unsafe_step_count: np.ndarray
    first_unsafe_step: np.ndarray
    signed_distance: np.ndarray
    margin: np.ndarray | None = None
    margin_set: np.ndarray | None = None
    margin_step: np.ndarray | None = None

    @property
    def depth(self) -> np.ndarray:
        """(B,) how deep the motion gets into any set (>= 0; 0 when safe)."""
        return np.maximum(-np.min(self.signed_distance, axis=1), 0.0)


@dataclass(frozen=True)
class StyleSafety:
    """Safety of one style against each unsafe set.

    Attributes
    ----------
    safe : bool
        No sampled step in any set.
    unsafe_steps : dict of str to np.ndarray of int
        Each set's label to the indices of its unsafe steps.
    signed_distance : dict of str to float
        Each set's label to the least signed distance over the steps, in the set's units.
    times : np.ndarray, shape (T,)
        Sample times from the primitive's start [s].
    """

    safe: bool
    unsafe_steps: dict[str, np.ndarray]
    signed_distance: dict[str, float]
    times: np.ndarray

    def unsafe_times(self) -> dict[str, np.ndarray]:
        """Times of the unsafe steps of each set.

        Returns
        -------
        dict of str to np.ndarray
            Each set's label to the times [s, from the primitive's start] of its unsafe steps.
        """
        return {name: self.times[steps] for name, steps in self.unsafe_steps.items()}


@dataclass(frozen=True)
class StyleMargin:
    """The margin of one style and the nearest style whose motion touches an unsafe set.

    Attributes
    ----------
    distance : float
        The margin, in style space (0 for an unsafe style; inf if no set is reachable).
    set_name : str or None
        Label of the set of the margin (None when no set is reachable).
    step : int or None
        Step of the margin (None when no set is reachable).
    nearest_style : np.ndarray, shape (L,), or None
        ``style + delta``, the nearest style whose motion touches the set (the style itself
        when unsafe; None when no set is reachable).
    """

    distance: float
    set_name: str | None
    step: int | None
    nearest_style: np.ndarray | None


@dataclass
class _SetData:
    unsafe_set: UnsafeSet
    jac: np.ndarray  # (T, m, L)
    tracks: list[tuple[int, bool]]  # (state variable, is velocity) of each coordinate
    prepared: _Prepared | None = field(default=None)




class SafetyCriterion:
    """Exact safety and margin of style vectors for one closed form and a list of unsafe sets.

    Body sets (the yaw makes their parts non-affine in the style): exact safety at every sampled
    step, a conservative (lower-bound) margin; the module docstring says how.

    Parameters
    ----------
    closed_form : ClosedForm
        The primitive's closed form for one duration and output grid.
    unsafe_sets : sequence of UnsafeSet
        The sets; each set's states are resolved against ``state_names``.
    state_names : sequence of str
        The N state variables of the primitive, in order.

    Raises
    ------
    ValueError
        If ``state_names`` does not have N names, an entry of ``unsafe_sets`` is not an unsafe
        set, or a set names an unknown state.
    """

    def __init__(
        self,
        closed_form: ClosedForm,
        unsafe_sets: Sequence[UnsafeSet],
        state_names: Sequence[str],
    ) -> None:
        if len(state_names) != closed_form.pdmp.n_dims:
            raise ValueError(
                f"state_names: {len(state_names)} names for a {closed_form.pdmp.n_dims}-D PDMP"
            )
        self.closed_form = closed_form
        self.unsafe_sets = list(unsafe_sets)
        self.state_names = tuple(state_names)
        self.n_styles = closed_form.pdmp.n_styles
        self.n_dims = closed_form.pdmp.n_dims
        self._sets: list[_SetData] = []
        keys: list[tuple[int, bool]] = []  # the (variable, velocity) tracks any set needs
        for index, unsafe_set in enumerate(self.unsafe_sets):
            if not isinstance(unsafe_set, UnsafeSet):
                raise ValueError(f"unsafe_sets[{index}]: not an unsafe set ({unsafe_set!r})")
            columns, velocity = resolve_states(unsafe_set.states, self.state_names,
                                               f"unsafe_sets[{index}].states")
            jac = np.where(velocity[None, :, None],
                           closed_form.phi_velocities[:, columns, :],
                           closed_form.phi_positions[:, columns, :])
            tracks = [(int(c), bool(v)) for c, v in zip(columns, velocity, strict=True)]
            keys += [key for key in tracks if key not in keys]
            self._sets.append(_SetData(unsafe_set, jac, tracks))
        # every track of a block of styles in one dense product: (B, L) @ (L, K T); cheaper here
        # than K small products on the (block-diagonal) style slices
        self._track_index = {key: k for k, key in enumerate(keys)}
        self._track_columns = np.array([c for c, _ in keys], dtype=int)
        phi = [(closed_form.phi_velocities if v else closed_form.phi_positions)[:, c, :].T
               for c, v in keys]  # each (L, T)
        self._track_phi = np.ascontiguousarray(np.hstack(phi)) if keys else np.zeros((0, 0))
        self._track_psi = np.stack([(closed_form.psi_velocities if v
                                     else closed_form.psi_positions).T for c, v in keys]
                                   ) if keys else np.zeros((0, 4, 0))  # (K, 4, T)
        # per-style starts and goals: [s, inputs] @ [Phi; Psi] in the same product, with the
        # input rows (j, n) of track k holding psi_k[j] where track k is state variable n
        n_tracks = len(keys)
        psi_rows = np.zeros((4, self.n_dims, n_tracks, self.n_steps))
        for k, (column, _) in enumerate(keys):
            psi_rows[:, column, k, :] = self._track_psi[k]
        self._track_phi_psi = np.ascontiguousarray(np.vstack(
            [self._track_phi, psi_rows.reshape(4 * self.n_dims, -1)])) if keys else None

    @property
    def n_steps(self) -> int:
        return self.closed_form.n_steps

    def _inputs(self, q0: np.ndarray, goal: np.ndarray, count: int) -> np.ndarray:
        """(B, 4, N) ``[q_init, qd_init, q0, goal]`` of fresh starts at rest."""
        q0 = np.broadcast_to(np.asarray(q0, dtype=float), (count, self.n_dims))
        goal = np.broadcast_to(np.asarray(goal, dtype=float), (count, self.n_dims))
        if not (np.all(np.isfinite(q0)) and np.all(np.isfinite(goal))):
            raise ValueError("q0, goal: NaN or inf")
        return np.stack([q0, np.zeros_like(q0), q0, goal], axis=1)

    def _check_styles(self, styles: np.ndarray) -> np.ndarray:
        styles = np.asarray(styles, dtype=float)
        if styles.ndim != 2 or styles.shape[1] != self.n_styles:
            raise ValueError(
                f"styles: expected shape (B, {self.n_styles}), got {styles.shape}"
            )
        if not np.all(np.isfinite(styles)):
            raise ValueError("styles: NaN or inf")
        return styles

    def projected_states(self, styles: np.ndarray, q0: np.ndarray, goal: np.ndarray,
                         set_index: int) -> np.ndarray:
        """The projected states ``z_t = A_t s + b_t`` of one set.

        Parameters
        ----------
        styles : np.ndarray, shape (B, L)
            Style vectors.
        q0 : np.ndarray, shape (N,) or (B, N)
            Start of the motion, shared or one per style (a fresh start at rest).
        goal : np.ndarray, shape (N,) or (B, N)
            Goal, shared or one per style.
        set_index : int
            Index of the set in ``unsafe_sets``.

        Returns
        -------
        np.ndarray, shape (B, T, m)
            The set's m coordinates at each of the T steps of each style's motion.

        Raises
        ------
        ValueError
            If ``styles`` is not (B, L) or an array is not finite.
        """
        styles = self._check_styles(styles)
        tracks = self._tracks(styles, self._inputs(q0, goal, len(styles)))
        return self._project(tracks, set_index)

    def _tracks(self, styles: np.ndarray, inputs: np.ndarray) -> np.ndarray:
        """(B, K, T) every needed position/velocity track of a block of styles."""
        count, n_tracks = len(styles), len(self._track_columns)
        selected = inputs[:, :, self._track_columns]  # (B, 4, K)
        if np.all(selected == selected[:1]):  # one start and goal for all: one offset
            values = (styles @ self._track_phi).reshape(count, n_tracks, self.n_steps)
            values += np.einsum("kjt,jk->kt", self._track_psi, selected[0])[None]
            return values
        augmented = np.hstack([styles, inputs.reshape(count, -1)])  # (B, L + 4 N)
        return (augmented @ self._track_phi_psi).reshape(count, n_tracks, self.n_steps)

    def _project(self, tracks: np.ndarray, set_index: int) -> np.ndarray:
        rows = [self._track_index[key] for key in self._sets[set_index].tracks]
        return np.ascontiguousarray(tracks[:, rows, :].transpose(0, 2, 1))

    def _prepared(self, set_index: int) -> _Prepared:
        data = self._sets[set_index]
        if data.prepared is None:
            data.prepared = data.unsafe_set._prepare(data.jac)
        return data.prepared

    def evaluate(
        self,
        styles: np.ndarray,
        q0: np.ndarray,
        goal: np.ndarray,
        margins: bool = False,
        chunk: int = 256,
    ) -> SafetyResult:
        """Safety (and optionally the margin) of B styles.

        Parameters
        ----------
        styles : np.ndarray, shape (B, L)
            Style vectors.
        q0 : np.ndarray, shape (N,) or (B, N)
            Start of the motion, shared or one per style (a fresh start at rest).
        goal : np.ndarray, shape (N,) or (B, N)
            Goal, shared or one per style.
        margins : bool
            Also compute the exact margin of every style.
        chunk : int
            Styles per block (bounds the memory to about ``chunk * T * m`` floats per set).

        Returns
        -------
        SafetyResult
            ``margin``, ``margin_set`` and ``margin_step`` only with ``margins``.

        Raises
        ------
        ValueError
            If ``styles`` is not (B, L) or an array is not finite.
        """
        styles = self._check_styles(styles)
        count, n_sets = len(styles), len(self._sets)
        q0 = np.asarray(q0, dtype=float)
        goal = np.asarray(goal, dtype=float)
        unsafe_count = np.zeros((count, n_sets), dtype=int)
        first = np.full((count, n_sets), -1, dtype=int)
        signed = np.full((count, n_sets), np.inf)
        margin = np.full(count, np.inf) if margins else None
        margin_set = np.full(count, -1, dtype=int) if margins else None
        margin_step = np.full(count, -1, dtype=int) if margins else None
        for start in range(0, count, chunk):
            block = slice(start, min(start + chunk, count))
            q0_block = q0[block] if q0.ndim == 2 else q0
            goal_block = goal[block] if goal.ndim == 2 else goal
            inputs = self._inputs(q0_block, goal_block, block.stop - block.start)
            tracks = self._tracks(styles[block], inputs)  # shared by the sets
            for k, data in enumerate(self._sets):
                coordinates = [tracks[:, self._track_index[key]] for key in data.tracks]
                distance = data.unsafe_set.signed_distance_of(coordinates)  # (b, T)
                inside = distance <= 0.0
                unsafe_count[block, k] = inside.sum(axis=1)
                first[block, k] = np.where(inside.any(axis=1), inside.argmax(axis=1), -1)
                signed[block, k] = distance.min(axis=1)
            if not margins:
                continue
            # an unsafe style's margin is 0 whichever set it enters: only safe styles are solved
            unsafe_block = np.any(unsafe_count[block] > 0, axis=1)
            margin[block] = np.where(unsafe_block, 0.0, np.inf)
            for k in range(n_sets):
                first_unsafe = first[block, k]
                margin_set[block] = np.where(unsafe_block & (margin_set[block] < 0)
                                             & (first_unsafe >= 0), k, margin_set[block])
                margin_step[block] = np.where(unsafe_block & (margin_set[block] == k),
                                              first_unsafe, margin_step[block])
            rows = np.flatnonzero(~unsafe_block)
            if len(rows) == 0:
                continue
            for k in range(n_sets):
                states = self._project(tracks[rows], k)
                value, step = self._block_margin(k, states, np.zeros(len(rows), dtype=bool))
                index = start + rows
                better = value < margin[index]
                margin[index] = np.where(better, value, margin[index])
                margin_set[index] = np.where(better, k, margin_set[index])
                margin_step[index] = np.where(better, step, margin_step[index])
        safe = ~np.any(unsafe_count > 0, axis=1)
        return SafetyResult(safe, unsafe_count, first, signed, margin, margin_set, margin_step)

    def _block_margin(self, set_index: int, states: np.ndarray,
                      unsafe: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Exact margin (b,) and its step (b,) of one set for a block of styles."""
        prepared = self._prepared(set_index)
        count = len(states)
        value = np.where(unsafe, 0.0, np.inf)
        step = np.zeros(count, dtype=int)
        todo = np.flatnonzero(~unsafe)
        if len(todo) == 0:
            return value, step
        bounds = prepared.lower_bounds(states[todo])  # (n, T)
        if prepared.exact_bounds:
            value[todo] = bounds.min(axis=1)
            step[todo] = bounds.argmin(axis=1)
            return value, step
        n_todo, n_steps = bounds.shape
        everyone = np.arange(n_todo)
        # first: exact at the few steps of least lower bound of each style
        n_first = min(4, n_steps)
        first = np.argpartition(bounds, n_first - 1, axis=1)[:, :n_first]
        exact = prepared.distances(states[todo[np.repeat(everyone, n_first)], first.ravel()],
                                   first.ravel()).reshape(n_todo, n_first)
        best = exact.min(axis=1)
        best_step = first[everyone, exact.argmin(axis=1)]
        # then every step whose lower bound is below the best so far (it might hold the
        # minimum; the others cannot), in increasing bound per style and in rounds of growing
        # size, dropping after each round the steps the improved best rules out
        candidate = bounds < best[:, None]
        candidate[everyone[:, None], first] = False
        rows, cols = np.nonzero(candidate)
        if len(rows):
            order = np.lexsort((bounds[rows, cols], rows))
            rows, cols = rows[order], cols[order]
            lows = bounds[rows, cols]
            row_start = np.r_[0, np.flatnonzero(np.diff(rows)) + 1]
            rank = np.arange(len(rows)) - np.repeat(row_start, np.diff(np.r_[row_start,
                                                                              len(rows)]))
            low_rank, width = 0, 8
            while low_rank <= rank.max():
                chosen = np.flatnonzero((rank >= low_rank) & (rank < low_rank + width)
                                        & (lows < best[rows]))
                low_rank, width = low_rank + width, width * 2
                if len(chosen) == 0:
                    if not np.any((rank >= low_rank) & (lows < best[rows])):
                        break
                    continue
                exact = prepared.distances(states[todo[rows[chosen]], cols[chosen]],
                                           cols[chosen])
                improved = np.full(n_todo, np.inf)
                np.minimum.at(improved, rows[chosen], exact)
                hit = exact == improved[rows[chosen]]
                better = improved < best
                best = np.where(better, improved, best)
                best_step[rows[chosen][hit & better[rows[chosen]]]] = cols[chosen][
                    hit & better[rows[chosen]]]
        value[todo] = best
        step[todo] = best_step
        return value, step

    def check(self, style: np.ndarray, q0: np.ndarray, goal: np.ndarray) -> StyleSafety:
        """Safety of one style, with the unsafe steps of every set.

        Parameters
        ----------
        style : np.ndarray, shape (L,)
            Style vector.
        q0 : np.ndarray, shape (N,)
            Start of the motion (a fresh start at rest).
        goal : np.ndarray, shape (N,)
            Goal.

        Returns
        -------
        StyleSafety
            Per set label the unsafe steps and the least signed distance.

        Raises
        ------
        ValueError
            If a vector is not finite or has the wrong length.
        """
        style = as_vector(style, "style", self.n_styles)
        unsafe_steps, signed = {}, {}
        for k, data in enumerate(self._sets):
            states = self.projected_states(style[None, :], q0, goal, k)[0]
            distance = data.unsafe_set.signed_distance(states)
            unsafe_steps[data.unsafe_set.label] = np.flatnonzero(distance <= 0.0)
            signed[data.unsafe_set.label] = float(distance.min())
        safe = not any(len(steps) for steps in unsafe_steps.values())
        return StyleSafety(safe, unsafe_steps, signed, self.closed_form.times.copy())

    def margin(self, style: np.ndarray, q0: np.ndarray, goal: np.ndarray) -> StyleMargin:
        """Margin of one style and the nearest style whose motion touches an unsafe set.

        Parameters
        ----------
        style : np.ndarray, shape (L,)
            Style vector.
        q0 : np.ndarray, shape (N,)
            Start of the motion (a fresh start at rest).
        goal : np.ndarray, shape (N,)
            Goal.

        Returns
        -------
        StyleMargin
            The margin (inf with no set, step and style when no set is reachable).

        Raises
        ------
        ValueError
            If a vector is not finite or has the wrong length.
        """
        style = as_vector(style, "style", self.n_styles)
        result = self.evaluate(style[None, :], q0, goal, margins=True)
        distance = float(result.margin[0])
        k = int(result.margin_set[0])
        if k < 0 or not np.isfinite(distance):
            return StyleMargin(math.inf, None, None, None)
        step = int(result.margin_step[0])
        if distance == 0.0:
            return StyleMargin(0.0, self._sets[k].unsafe_set.label, step, style.copy())
        states = self.projected_states(style[None, :], q0, goal, k)[0]
        delta = self._prepared(k).delta(states[step], step)
        return StyleMargin(distance, self._sets[k].unsafe_set.label, step, style + delta)


class PrimitiveSafety:
    """The criterion for a generalizing primitive.

    Styles come from its mapping, one closed form per duration
    (:meth:`GeneralizedPrimitive.closed_form`), one :class:`SafetyCriterion` each. When no set
    is over a velocity, :meth:`evaluate_styles` checks styles of every duration with one
    criterion: the primitive's plans are fresh starts at rest sampled from 0 to ``tau`` on
    ``n_steps`` samples, so ``dt / tau = 1 / (n_steps - 1)`` whatever ``tau``, and the positions'
    ``Phi`` and ``Psi`` (eq. 4.6-4.8: the step's ``A`` and the input's ``c1 dt^2 = a1 (dt/tau)^2``,
    the phase ``chi(t / tau)``) depend on ``dt / tau`` alone (the same to round-off, about
    1e-13 relative; the velocities scale with ``1 / tau``, so velocity sets keep one criterion
    per duration). A regressed duration gives every environment its own, and building one
    closed form and criterion per environment was most of a management check.

    Parameters
    ----------
    primitive : GeneralizedPrimitive
        The PDMP with its environment-to-style mapping.
    unsafe_sets : sequence of UnsafeSet
        The unsafe sets.
    state_names : sequence of str
        The primitive's N state variables, in order.
    """

    def __init__(self, primitive: GeneralizedPrimitive, unsafe_sets: Sequence[UnsafeSet],
                 state_names: Sequence[str]) -> None:
        self.primitive = primitive
        self.unsafe_sets = list(unsafe_sets)
        self.state_names = tuple(state_names)
        self._criteria: dict[float, SafetyCriterion] = {}
        try:
            self._positions_only = all(
                not np.any(resolve_states(unsafe_set.states, self.state_names, "states")[1])
                for unsafe_set in self.unsafe_sets)
        except (AttributeError, ValueError):  # the criterion itself says what is wrong
            self._positions_only = False

    def criterion(self, duration_s: float | None = None) -> SafetyCriterion:
        """The (cached) criterion of the closed form for one duration (at most
        ``_MAX_CACHED_CRITERIA`` kept: each holds its closed form's matrices, tens of MB, and a
        regressed duration gives every environment its own).

        Parameters
        ----------
        duration_s : float, optional
            Execution time [s] (rounded as :meth:`GeneralizedPrimitive.closed_form` does); None:
            the primitive's constant duration.

        Returns
        -------
        SafetyCriterion
            Over the primitive's output grid for that duration.

        Raises
        ------
        ValueError
            As :class:`SafetyCriterion`.
        """
        closed = self.primitive.closed_form(duration_s)
        key = closed.duration_s
        if key not in self._criteria:
            if len(self._criteria) >= _MAX_CACHED_CRITERIA:  # bounded, like the closed forms
                self._criteria.clear()
            self._criteria[key] = SafetyCriterion(closed, self.unsafe_sets, self.state_names)
        return self._criteria[key]

    def styles(self, env_params: np.ndarray) -> np.ndarray:
        """Generalized styles for B environments.

        Parameters
        ----------
        env_params : np.ndarray, shape (B, k)
            Environment parameters.

        Returns
        -------
        np.ndarray, shape (B, L)
            The mapping's mean styles.

        Raises
        ------
        ValueError
            If ``env_params`` is not a finite matrix of k columns.
        """
        env_params = as_matrix(env_params, "env_params", self.primitive.n_env_params)
        return np.atleast_2d(self.primitive.style_mapping.predict(env_params).mean)

    def evaluate_styles(self, styles: np.ndarray, durations_s: np.ndarray, q0: np.ndarray,
                        goal: np.ndarray, margins: bool = False) -> SafetyResult:
        """Safety of styles run for their durations from their starts to their goals.

        Styles whose durations agree to 0.1 ms share one criterion.

        Parameters
        ----------
        styles : np.ndarray, shape (B, L)
            Style vectors.
        durations_s : np.ndarray, shape (B,)
            Execution time of each [s] (a scalar is broadcast).
        q0 : np.ndarray, shape (B, N)
            Starts (an (N,) start is broadcast).
        goal : np.ndarray, shape (B, N)
            Goals (an (N,) goal is broadcast).
        margins : bool
            Also compute the exact margins.

        Returns
        -------
        SafetyResult
            For the B styles, in their order.

        Raises
        ------
        ValueError
            As :meth:`SafetyCriterion.evaluate`.
        """
        styles = np.asarray(styles, dtype=float)
        count = len(styles)
        durations = np.broadcast_to(np.asarray(durations_s, dtype=float), (count,))
        q0 = np.broadcast_to(np.asarray(q0, dtype=float), (count, self.primitive.pdmp.n_dims))
        goal = np.broadcast_to(np.asarray(goal, dtype=float), (count, self.primitive.pdmp.n_dims))
        keys = np.round(durations, 4)
        if self._positions_only and count:
            # positions of a fresh start at rest sampled over [0, tau] depend on tau only through
            # dt / tau = 1 / (n_steps - 1): one criterion for every duration (class docstring)
            return self.criterion(float(keys[0])).evaluate(styles, q0, goal, margins=margins)
        parts: list[tuple[np.ndarray, SafetyResult]] = []
        for key in np.unique(keys):
            rows = np.flatnonzero(keys == key)
            result = self.criterion(float(key)).evaluate(styles[rows], q0[rows], goal[rows],
                                                         margins=margins)
            parts.append((rows, result))
        return _merge(parts, count, len(self.unsafe_sets), margins)

    def evaluate_environments(self, env_params: np.ndarray, q0: np.ndarray, goal: np.ndarray,
                              margins: bool = False) -> tuple[np.ndarray, SafetyResult]:
        """Generalized styles for B environments and their safety.

        Parameters
        ----------
        env_params : np.ndarray, shape (B, k)
            Environment parameters.
        q0 : np.ndarray, shape (N,) or (B, N)
            Starts.
        goal : np.ndarray, shape (N,) or (B, N)
            Goals.
        margins : bool
            Also compute the exact margins.

        Returns
        -------
        styles : np.ndarray, shape (B, L)
            The mapping's styles.
        result : SafetyResult
            Their safety, each run for the primitive's duration for its environment.

        Raises
        ------
        ValueError
            If ``env_params`` is not a finite matrix of k columns, or as
            :meth:`SafetyCriterion.evaluate`.
        """
        env_params = as_matrix(env_params, "env_params", self.primitive.n_env_params)
        styles = self.styles(env_params)
        durations = np.array([self.primitive.duration_for(r) for r in env_params])
        return styles, self.evaluate_styles(styles, durations, q0, goal, margins)


def _merge(parts: list[tuple[np.ndarray, SafetyResult]], count: int, n_sets: int,
           margins: bool) -> SafetyResult:
    safe = np.zeros(count, dtype=bool)
    unsafe_count = np.zeros((count, n_sets), dtype=int)
    first = np.full((count, n_sets), -1, dtype=int)
    signed = np.full((count, n_sets), np.inf)
    margin = np.full(count, np.inf) if margins else None
    margin_set = np.full(count, -1, dtype=int) if margins else None
    margin_step = np.full(count, -1, dtype=int) if margins else None
    for rows, result in parts:
        safe[rows] = result.safe
        unsafe_count[rows] = result.unsafe_step_count
        first[rows] = result.first_unsafe_step
        signed[rows] = result.signed_distance
        if margins:
            margin[rows] = result.margin
            margin_set[rows] = result.margin_set
            margin_step[rows] = result.margin_step
    return SafetyResult(safe, unsafe_count, first, signed, margin, margin_set, margin_step)


def trajectory_signed_distances(
    unsafe_sets: Sequence[UnsafeSet],
    state_names: Sequence[str],
    positions: np.ndarray,
    velocities: np.ndarray | None = None,
) -> dict[str, np.ndarray]:
    """Signed distance of a sampled trajectory to each set, by label.

    Parameters
    ----------
    unsafe_sets : sequence of UnsafeSet
        The sets.
    state_names : sequence of str
        The N state variables, in order.
    positions : np.ndarray, shape (T, N)
        The trajectory's states in the scenario's frame.
    velocities : np.ndarray, shape (T, N), optional
        Their velocities, needed only by sets over velocities.

    Returns
    -------
    dict of str to np.ndarray
        Each set's label to its signed distance at each sample, shape (T,) (<= 0: unsafe).

    Raises
    ------
    ValueError
        If a set names an unknown state, or needs velocities and none are given.
    """
    positions = np.asarray(positions, dtype=float)
    out = {}
    for index, unsafe_set in enumerate(unsafe_sets):
        columns, velocity = resolve_states(unsafe_set.states, state_names,
                                           f"unsafe_sets[{index}].states")
        if velocity.any() and velocities is None:
            raise ValueError(f"velocities: needed by unsafe set {unsafe_set.label!r}")
        source = np.where(velocity[None, :], 0.0 if velocities is None else
                          np.asarray(velocities, dtype=float)[:, columns], positions[:, columns])
        out[unsafe_set.label] = unsafe_set.signed_distance(source)
    return out
