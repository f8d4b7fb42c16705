"""Gaussian kernels over the phase, fitted by locally weighted regression (thesis eq. 2.2-2.3, 3.4).

A function of the phase is represented as

.. math::

    b(\\chi) = \\frac{\\sum_i w_i \\Phi_i(\\chi)}{\\sum_i \\Phi_i(\\chi)} \\chi, \\qquad
    \\Phi_i(\\chi) = \\exp\\left(-\\frac{(\\chi - d_i)^2}{2 \\sigma_i^2}\\right)

with centres ``d_i`` at the phases of equally spaced times (dense where the phase decays slowly) and
widths proportional to the spacing. Each weight is fitted by LWR (Schaal and Atkeson): the local
model ``b ~ w_i chi`` weighted by kernel ``i``,

.. math::

    w_i = \\frac{\\sum_j \\Phi_i(\\chi_j) \\chi_j b_j}{\\sum_j \\Phi_i(\\chi_j) \\chi_j^2}.

``fit(..., method="least_squares")`` solves the thesis's eq. 3.4 globally instead (ridge-regularized
least squares over all kernels at once); it is about two orders of magnitude more accurate on smooth
demonstrations and costs one small solve.

The same kernels serve the single-demonstration DMP (one function per state variable) and the
PDMP's basis functions (one function per style component).
"""

from __future__ import annotations

import numpy as np

from pdmp._checks import as_matrix, as_vector, check_positive

__all__ = ["KernelBasis"]


class KernelBasis:
    """Normalized Gaussian kernels on the phase ``chi`` in (0, 1] (thesis eq. (2.2)-(2.3)).

    Parameters
    ----------
    n_kernels : int
        Number of kernels (at least 2).
    phase_decay : float
        ``a_chi`` of the canonical system (> 0); centres sit at
        ``exp(-a_chi * i / (n_kernels - 1))``, i = 0..n_kernels-1.
    width_factor : float
        Kernel sigma as a multiple of the spacing to the next centre (> 0).

    Raises
    ------
    ValueError
        If ``n_kernels < 2`` or ``phase_decay`` or ``width_factor`` is not a finite number > 0.
    """

    def __init__(self, n_kernels: int, phase_decay: float, width_factor: float = 0.5) -> None:
        if int(n_kernels) < 2:
            raise ValueError("n_kernels: need at least 2 kernels")
        check_positive(phase_decay, "phase_decay")
        check_positive(width_factor, "width_factor")
        self.n_kernels = int(n_kernels)
        self.phase_decay = float(phase_decay)
        self.width_factor = float(width_factor)
        self.centers = np.exp(-self.phase_decay * np.linspace(0.0, 1.0, self.n_kernels))
        spacing = np.abs(np.diff(self.centers))
        sigma = self.width_factor * np.append(spacing, spacing[-1])
        self._inv_two_sigma_sq = 1.0 / (2.0 * sigma**2)

    def kernels(self, chi: np.ndarray | float) -> np.ndarray:
        """Unnormalized kernels ``Phi_i(chi)`` (thesis eq. (2.3)).

        Parameters
        ----------
        chi : float or np.ndarray, shape (P,)
            Phases.

        Returns
        -------
        np.ndarray, shape (P, n_kernels)
            ``exp(-(chi - d_i)^2 / (2 sigma_i^2))``; a scalar phase gives one row.
        """
        chi = np.atleast_1d(np.asarray(chi, dtype=float))
        return np.exp(-((chi[:, None] - self.centers) ** 2) * self._inv_two_sigma_sq)

    def evaluate(self, chi: np.ndarray | float) -> np.ndarray:
        """Features ``Phi_i(chi) chi / sum_i Phi_i(chi)`` (thesis eq. (2.2) without the weights).

        Parameters
        ----------
        chi : float or np.ndarray, shape (P,)
            Phases.

        Returns
        -------
        np.ndarray, shape (n_kernels,) or (P, n_kernels)
            One row of features for a scalar phase, one per phase otherwise; the function values are
            ``evaluate(chi) @ weights``.
        """
        scalar = np.ndim(chi) == 0
        psi = self.kernels(chi)
        chi_col = np.atleast_1d(np.asarray(chi, dtype=float))[:, None]
        features = psi * (chi_col / np.maximum(psi.sum(axis=1, keepdims=True), 1e-300))
        return features[0] if scalar else features

    def fit(
        self, chi: np.ndarray, targets: np.ndarray, method: str = "lwr", ridge: float = 1e-9
    ) -> np.ndarray:
        """Weights for each target column, by LWR or by global least squares (thesis eq. (3.4)).

        Parameters
        ----------
        chi : np.ndarray, shape (P,)
            Phases of the samples.
        targets : np.ndarray, shape (P, D)
            Function values at those phases, one column per function (a vector is one column).
        method : str
            ``"lwr"`` (per-kernel locally weighted regression) or ``"least_squares"``.
        ridge : float
            Tikhonov weight of ``"least_squares"``, relative to the features' mean energy
            ``trace(F^T F) / n_kernels``.

        Returns
        -------
        np.ndarray, shape (n_kernels, D)
            The weights.

        Raises
        ------
        ValueError
            If ``chi`` or ``targets`` is not finite, their row counts differ, or ``method`` is
            unknown.
        """
        chi = as_vector(chi, "chi")
        targets = as_matrix(targets, "targets")
        if targets.shape[0] != chi.shape[0]:
            raise ValueError(f"targets: {targets.shape[0]} rows but chi has {chi.shape[0]}")
        if method == "least_squares":
            features = self.evaluate(chi)  # (P, K)
            gram = features.T @ features
            gram[np.diag_indices_from(gram)] += ridge * np.trace(gram) / self.n_kernels
            return np.linalg.solve(gram, features.T @ targets)
        if method != "lwr":
            raise ValueError(f"method: expected 'lwr' or 'least_squares', got {method!r}")
        psi = self.kernels(chi)  # (P, K)
        numerator = psi.T @ (chi[:, None] * targets)  # (K, D)
        denominator = psi.T @ (chi**2)  # (K,)
        return numerator / np.maximum(denominator, 1e-12)[:, None]
