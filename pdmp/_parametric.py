"""Parametric DMPs: style parameters and basis functions from many demonstrations (thesis 3.1).

For each state variable ``n`` the target forcing terms of the M demonstrations, resampled onto the
same ``Lbar`` phase points, form ``F_n`` (M x Lbar). Its SVD ``F_n = U S V^T`` gives

* the style parameters ``S_n^T`` = the first ``L_n`` columns of ``U`` (M x L_n), and
* the target basis ``B_n`` = the first ``L_n`` rows of ``S V^T`` (L_n x Lbar),

with ``L_n`` the smallest count whose singular values reach ``energy_threshold`` of their sum.
Each basis row is made a continuous function ``b_n^l(chi)`` of the phase by kernel regression
(eq. 3.4, :class:`pdmp._basis.KernelBasis`), so the primitive runs at any ``dt`` and duration.
Online the forcing term is ``f_n(chi) = s_n^T b_n(chi)`` (eq. 3.2) and the whole style vector of a
motion is ``s = [s_1; ...; s_N]`` of length ``L = sum_n L_n``.

Each demonstration's target forcing term is computed on its own time grid with its own duration as
``tau``, so the basis is expressed in phase and is independent of the demonstrations' durations.

Two options make a reproduction independent of the rollout step (both off by default, so every
other scenario keeps its numbers): ``targets = "spline"`` takes ``qd`` and ``qdd`` of the target
forcing term from a cubic spline through the demonstration's own samples (continuous derivatives,
:func:`pdmp._dmp.spline_target_forcing`) instead of the differences at the fit grid, and
``rollout = "exact"`` makes :mod:`pdmp._rollout` integrate the continuous transformation
system exactly for an input linear between samples. Together the closed form follows the
continuous motion at any number of steps.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from pdmp._basis import KernelBasis
from pdmp._checks import as_matrix, as_vector
from pdmp._dmp import DMPGains, phase, resample_many, spline_target_forcing, target_forcing

__all__ = ["PDMP", "styles_for_energy"]


def styles_for_energy(singular_values: np.ndarray, energy_threshold: float) -> int:
    """Smallest ``L_n`` with ``sum(sigma[:L_n]) / sum(sigma) >= energy_threshold`` (at least 1).

    Parameters
    ----------
    singular_values : np.ndarray, shape (M,)
        Singular values of one state variable's target matrix ``F_n`` (eq. (3.3)), non-negative,
        in decreasing order.
    energy_threshold : float
        Share of their sum to keep, in (0, 1].

    Returns
    -------
    int
        ``L_n``, the number of style parameters of that state variable; 1 when every singular
        value is 0.

    Raises
    ------
    ValueError
        If ``energy_threshold`` is not in (0, 1].
    """
    if not 0.0 < energy_threshold <= 1.0:
        raise ValueError(f"energy_threshold: must be in (0, 1], got {energy_threshold!r}")
    total = float(np.sum(singular_values))
    if total <= 0.0:
        return 1  # this variable never needs a forcing term; keep one (zero) component
    share = np.cumsum(singular_values) / total
    return int(np.searchsorted(share, energy_threshold - 1e-12) + 1)


class PDMP:
    """Parametric DMP learned from M demonstrations of an N-dimensional motion (thesis 3.1).

    Parameters
    ----------
    n_dims : int
        Number of state variables N (>= 1).
    n_phase_points : int
        ``Lbar``, samples per demonstration after resampling (>= 3).
    energy_threshold : float
        Share of the singular-value sum kept per state variable, in (0, 1] (thesis: 0.9).
    n_kernels : int
        Gaussian kernels per basis function.
    basis_fit : str
        ``"lwr"`` (thesis) or ``"least_squares"``, see :meth:`KernelBasis.fit`.
    gains : DMPGains, optional
        DMP gains shared by all state variables (default: ``DMPGains()``).
    targets : str
        ``"discrete"`` (the target forcing term inverts the Euler step at the fit grid) or
        ``"spline"`` (continuous derivatives of a spline through the samples; module docstring).
    rollout : str
        ``"euler"`` or ``"exact"``: how :mod:`pdmp._rollout` integrates this primitive.

    Attributes
    ----------
    styles_per_dim_ : list of int
        ``L_n`` for each of the N state variables (after :meth:`fit`, as all of these).
    style_matrix_ : np.ndarray, shape (M, L)
        Row m is the style vector ``s^m`` of demonstration m.
    basis_weights_ : list of N np.ndarray, each shape (n_kernels, L_n)
        Kernel weights of each state variable's basis functions.
    singular_values_ : list of N np.ndarray, each shape (M,)
        Singular values of each ``F_n``.
    durations_ : np.ndarray, shape (M,)
        Each demonstration's duration [s].
    starts_, goals_ : np.ndarray, shape (M, N)
        Each demonstration's first and last sample.

    Raises
    ------
    ValueError
        If an option is out of range or not one of its choices.
    """

    def __init__(
        self,
        n_dims: int,
        n_phase_points: int = 201,
        energy_threshold: float = 0.9,
        n_kernels: int = 50,
        basis_fit: str = "lwr",
        gains: DMPGains | None = None,
        targets: str = "discrete",
        rollout: str = "euler",
    ) -> None:
        if targets not in ("discrete", "spline"):
            raise ValueError(f"targets: expected 'discrete' or 'spline', got {targets!r}")
        if rollout not in ("euler", "exact"):
            raise ValueError(f"rollout: expected 'euler' or 'exact', got {rollout!r}")
        self.targets = targets
        self.rollout = rollout
        if int(n_dims) < 1:
            raise ValueError("n_dims: must be at least 1")
        if int(n_phase_points) < 3:
            raise ValueError("n_phase_points: must be at least 3")
        if basis_fit not in ("lwr", "least_squares"):
            raise ValueError(f"basis_fit: expected 'lwr' or 'least_squares', got {basis_fit!r}")
        styles_for_energy(np.ones(1), energy_threshold)  # validates the threshold
        self.n_dims = int(n_dims)
        self.n_phase_points = int(n_phase_points)
        self.energy_threshold = float(energy_threshold)
        self.basis_fit = basis_fit
        self.gains = gains or DMPGains()
        self.basis = KernelBasis(n_kernels, self.gains.phase_decay)
        self.styles_per_dim_: list[int] = []
        self.style_matrix_ = np.zeros((0, 0))
        self.basis_weights_: list[np.ndarray] = []
        self.singular_values_: list[np.ndarray] = []
        self.durations_ = np.zeros(0)
        self.starts_ = np.zeros((0, self.n_dims))
        self.goals_ = np.zeros((0, self.n_dims))

    # ------------------------------------------------------------------ learning
    def fit(self, times: Sequence[np.ndarray], positions: Sequence[np.ndarray]) -> PDMP:
        """Learn style parameters and basis functions (thesis eq. (3.3)-(3.4)).

        Parameters
        ----------
        times : sequence of M np.ndarray, each shape (T_m,)
            Each demonstration's sample times [s], strictly increasing, T_m >= 3 (the T_m may
            differ).
        positions : sequence of M np.ndarray, each shape (T_m, N)
            Each demonstration's samples; resampled onto ``n_phase_points`` uniform samples.

        Returns
        -------
        PDMP
            ``self``, fitted.

        Raises
        ------
        ValueError
            If there are fewer than 2 demonstrations, the two sequences differ in length, or a
            demonstration is not finite, does not have N columns, or its times are not strictly
            increasing over at least 3 samples.
        """
        if len(times) != len(positions):
            raise ValueError(
                f"times: {len(times)} demonstrations but positions has {len(positions)}"
            )
        n_demos = len(positions)
        if n_demos < 2:
            raise ValueError(f"demonstrations: a PDMP needs at least 2, got {n_demos}")
        durations = np.empty(n_demos)
        checked_times, checked_positions = [], []
        for m, (demo_times, demo_positions) in enumerate(zip(times, positions, strict=True)):
            demo_times = as_vector(demo_times, f"demonstration {m} times")
            demo_positions = as_matrix(
                demo_positions, f"demonstration {m} positions", n_cols=self.n_dims
            )
            if demo_positions.shape[0] != demo_times.shape[0]:
                raise ValueError(
                    f"demonstration {m} positions: {demo_positions.shape[0]} samples but its "
                    f"times has {demo_times.shape[0]}"
                )
            if demo_times.shape[0] < 3 or np.any(np.diff(demo_times) <= 0.0):
                raise ValueError(
                    f"demonstration {m} times: need >= 3 strictly increasing samples"
                )
            durations[m] = demo_times[-1] - demo_times[0]
            checked_times.append(demo_times)
            checked_positions.append(demo_positions)
        resampled = resample_many(checked_times, checked_positions, self.n_phase_points)
        n_steps = self.n_phase_points - 1
        if self.targets == "spline":
            forcing = np.stack([
                spline_target_forcing(checked_times[m], checked_positions[m],
                                      self.n_phase_points, self.gains)
                for m in range(n_demos)])  # (M, Lbar, N)
            chi = phase(np.linspace(0.0, 1.0, self.n_phase_points), 1.0, self.gains)
        else:
            forcing = np.stack(
                [target_forcing(resampled[m], durations[m], self.gains) for m in range(n_demos)]
            )  # (M, Lbar - 1, N)
            chi = phase(np.arange(n_steps) / n_steps, 1.0, self.gains)  # same for every demo
        self.styles_per_dim_, self.basis_weights_, self.singular_values_ = [], [], []
        styles = []
        for n in range(self.n_dims):
            u, sigma, vt = np.linalg.svd(forcing[:, :, n], full_matrices=False)
            n_styles = styles_for_energy(sigma, self.energy_threshold)
            target_basis = sigma[:n_styles, None] * vt[:n_styles]  # (L_n, Lbar - 1)
            self.basis_weights_.append(
                self.basis.fit(chi, target_basis.T, method=self.basis_fit)
            )
            self.styles_per_dim_.append(n_styles)
            self.singular_values_.append(sigma)
            styles.append(u[:, :n_styles])
        self.style_matrix_ = np.hstack(styles)
        self.durations_ = durations
        self.starts_ = resampled[:, 0].copy()
        self.goals_ = resampled[:, -1].copy()
        return self

    # ------------------------------------------------------------------ evaluation
    @property
    def n_styles(self) -> int:
        """``L``, the length of a style vector."""
        return int(sum(self.styles_per_dim_))

    @property
    def n_demos(self) -> int:
        return int(self.style_matrix_.shape[0])

    def style_slices(self) -> list[slice]:
        """Slice of the style vector that belongs to each state variable.

        Returns
        -------
        list of N slice
            ``style[slices[n]]`` is ``s_n`` (length ``L_n``).
        """
        bounds = np.concatenate([[0], np.cumsum(self.styles_per_dim_)]).astype(int)
        return [slice(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:], strict=True)]

    def _check_fitted(self) -> None:
        if not self.styles_per_dim_:
            raise RuntimeError("PDMP: call fit() first")

    def basis_values(self, chi: np.ndarray | float) -> list[np.ndarray]:
        """Basis functions ``b_n(chi)`` (thesis eq. (3.2)).

        Parameters
        ----------
        chi : float or np.ndarray, shape (P,)
            Phases.

        Returns
        -------
        list of N np.ndarray, each shape (P, L_n)
            Basis function values of each state variable (P = 1 for a scalar phase).

        Raises
        ------
        RuntimeError
            Before :meth:`fit`.
        """
        self._check_fitted()
        features = self.basis.evaluate(np.atleast_1d(np.asarray(chi, dtype=float)))
        return [features @ weights for weights in self.basis_weights_]

    def check_style(self, style: np.ndarray) -> np.ndarray:
        """Validate a style vector.

        Parameters
        ----------
        style : np.ndarray, shape (L,)
            A style vector.

        Returns
        -------
        np.ndarray, shape (L,)
            ``style`` as a float array.

        Raises
        ------
        ValueError
            If ``style`` is not a finite vector of length ``L``.
        RuntimeError
            Before :meth:`fit`.
        """
        self._check_fitted()
        return as_vector(style, "style", self.n_styles)

    def forcing(self, chi: np.ndarray | float, style: np.ndarray) -> np.ndarray:
        """Forcing term ``f_n(chi) = s_n^T b_n(chi)`` (thesis eq. (3.2)).

        Parameters
        ----------
        chi : float or np.ndarray, shape (P,)
            Phases.
        style : np.ndarray, shape (L,)
            Style vector.

        Returns
        -------
        np.ndarray, shape (N,) or (P, N)
            ``f`` for a scalar phase, one row per phase otherwise.

        Raises
        ------
        ValueError
            If ``style`` is not a finite vector of length ``L``.
        """
        style = self.check_style(style)
        values = self.basis_values(chi)
        forcing = np.stack(
            [b @ style[sl] for b, sl in zip(values, self.style_slices(), strict=True)], axis=1
        )
        return forcing[0] if np.ndim(chi) == 0 else forcing

    # ------------------------------------------------------------------ persistence
    def to_arrays(self) -> dict[str, np.ndarray]:
        """Everything needed to rebuild the fitted PDMP, as named arrays.

        Returns
        -------
        dict of str to np.ndarray
            ``settings`` (the constructor's options), ``styles_per_dim``, ``style_matrix``,
            ``durations``, ``starts``, ``goals`` and per state variable n ``basis_weights_<n>`` and
            ``singular_values_<n>``; :meth:`from_arrays` reads them back.

        Raises
        ------
        RuntimeError
            Before :meth:`fit`.
        """
        self._check_fitted()
        arrays = {
            "settings": np.array(
                [self.n_dims, self.n_phase_points, self.energy_threshold, self.basis.n_kernels,
                 self.basis.width_factor, self.gains.spring, self.gains.damping,
                 self.gains.phase_decay, float(self.basis_fit == "least_squares"),
                 float(self.targets == "spline"), float(self.rollout == "exact")],
                dtype=float,
            ),
            "styles_per_dim": np.asarray(self.styles_per_dim_, dtype=np.int64),
            "style_matrix": self.style_matrix_,
            "durations": self.durations_,
            "starts": self.starts_,
            "goals": self.goals_,
        }
        for n in range(self.n_dims):
            arrays[f"basis_weights_{n}"] = self.basis_weights_[n]
            arrays[f"singular_values_{n}"] = self.singular_values_[n]
        return arrays

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray]) -> PDMP:
        """Inverse of :meth:`to_arrays`.

        Parameters
        ----------
        arrays : dict of str to np.ndarray
            The arrays :meth:`to_arrays` wrote (a file with the 9 settings of older versions reads
            with ``targets="discrete"`` and ``rollout="euler"``).

        Returns
        -------
        PDMP
            The fitted primitive.

        Raises
        ------
        ValueError
            If a ``basis_weights_<n>`` does not have the shape the settings give.
        """
        settings = arrays["settings"]
        n_dims = int(settings[0])
        pdmp = cls(
            n_dims,
            n_phase_points=int(settings[1]),
            energy_threshold=float(settings[2]),
            n_kernels=int(settings[3]),
            basis_fit="least_squares" if settings[8] > 0.5 else "lwr",
            gains=DMPGains(float(settings[5]), float(settings[6]), float(settings[7])),
            # files written before the two options hold 9 settings: the defaults
            targets="spline" if len(settings) > 9 and settings[9] > 0.5 else "discrete",
            rollout="exact" if len(settings) > 10 and settings[10] > 0.5 else "euler",
        )
        pdmp.basis = KernelBasis(int(settings[3]), pdmp.gains.phase_decay, float(settings[4]))
        pdmp.styles_per_dim_ = [int(v) for v in arrays["styles_per_dim"]]
        pdmp.style_matrix_ = np.asarray(arrays["style_matrix"], dtype=float)
        pdmp.durations_ = np.asarray(arrays["durations"], dtype=float)
        pdmp.starts_ = np.asarray(arrays["starts"], dtype=float)
        pdmp.goals_ = np.asarray(arrays["goals"], dtype=float)
        pdmp.basis_weights_ = [np.asarray(arrays[f"basis_weights_{n}"]) for n in range(n_dims)]
        pdmp.singular_values_ = [np.asarray(arrays[f"singular_values_{n}"]) for n in range(n_dims)]
        for n, weights in enumerate(pdmp.basis_weights_):
            if weights.shape != (pdmp.basis.n_kernels, pdmp.styles_per_dim_[n]):
                raise ValueError(
                    f"basis_weights_{n}: shape {weights.shape} does not match the model"
                )
        return pdmp
