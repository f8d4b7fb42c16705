"""Mapping functions from environment parameters to style parameters (thesis 3.2.2).

* :class:`GPRMapping` — Gaussian-process regression with a Gaussian (squared-exponential, ARD)
  kernel, interpolating its training data (zero empirical error, eq. 3.5-3.6):

  .. math::

      s_{new} = \\bar s + k(r_{new}, R)\\, K(R, R)^{-1} (S^T - \\bar s)

  ``alpha = K(R, R)^-1 (S^T - mean)`` is precomputed by Cholesky with a tiny jitter, so a
  prediction costs one kernel vector and one (M x L) product, O(M L). Inputs are normalized to zero
  mean and unit standard deviation over the training set; the prior mean is the training mean (so a
  request far from every demonstration falls back to the average style, and is flagged by the
  variance, instead of to a zero forcing term). Length scales are fitted offline by maximizing the
  marginal likelihood of all outputs, sharing one signal variance that is profiled out.
  The predictive variance is returned as a fraction of the prior variance, in [0, 1]: near 0 at a
  demonstration, near 1 far from all of them.
* :class:`LinearMapping` — least squares ``S = beta [R; 1]`` (the thesis's linear baseline).
* :class:`LWRMapping` — locally weighted linear regression (the thesis's LWR baseline, Fig. 3.2).

All mappings share ``fit(env_params (M, k), outputs (M, d))`` and
``predict(env_params (k,) or (B, k)) -> Prediction(mean, variance)``.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
from scipy.linalg import cho_factor, cho_solve, solve_triangular
from scipy.optimize import minimize

from pdmp._checks import as_matrix, check_finite, check_positive, non_negative_number

__all__ = ["Prediction", "GPRMapping", "LinearMapping", "LWRMapping", "make_mapping"]


class Prediction(NamedTuple):
    """Mapping output: the predicted mean and, for a GP, its normalized variance.

    Attributes
    ----------
    mean : np.ndarray, shape (d,) or (B, d)
        Predicted outputs for one environment, or for each of B.
    variance : float or np.ndarray, shape (B,), or None
        The GP's predictive variance as a fraction of the prior variance, in [0, 1] (near 0 at a
        demonstration, near 1 far from all); None for the non-GP mappings.
    """

    mean: np.ndarray
    variance: np.ndarray | float | None


class _Normalizer:
    """Per-column affine normalization ``(x - mean) / scale``; constant columns get scale 1."""

    def __init__(self, data: np.ndarray) -> None:
        self.mean = data.mean(axis=0)
        std = data.std(axis=0)
        self.scale = np.where(std > 1e-12 * (1.0 + np.abs(self.mean)), std, 1.0)

    def __call__(self, data: np.ndarray) -> np.ndarray:
        return (data - self.mean) / self.scale


def _check_training(env_params: np.ndarray, outputs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    env_params = as_matrix(env_params, "env_params")
    outputs = as_matrix(outputs, "outputs")
    if env_params.shape[0] != outputs.shape[0]:
        raise ValueError(
            f"outputs: {outputs.shape[0]} rows but env_params has {env_params.shape[0]}"
        )
    if env_params.shape[0] < 2:
        raise ValueError(
            f"env_params: need at least 2 training environments, got {env_params.shape[0]}"
        )
    return env_params, outputs


def _query(env_params: object, n_features: int) -> tuple[np.ndarray, bool]:
    """Validate a query, returning (B, k) and whether it was a single vector."""
    array = np.asarray(env_params, dtype=float)
    single = array.ndim == 1
    array = np.atleast_2d(array)
    if array.ndim != 2 or array.shape[1] != n_features:
        raise ValueError(
            f"env_params: expected {n_features} environment parameters per environment, "
            f"got shape {np.shape(env_params)}"
        )
    check_finite(array, "env_params")
    return array, single


class GPRMapping:
    """GP regression from environment parameters to outputs (thesis eq. (3.5)-(3.6)).

    With ``z = (x - mean_x) / scale_x`` the normalized environment parameters (k,), the
    prediction is ``m(z) + k(z)^T (K + noise I)^-1 (Y - m(Z))`` with the squared-exponential
    correlation ``k`` (ARD length scales) and the mean function ``m``:

    - ``mean = "constant"``: ``m(z) = mean of Y`` (the thesis's GPR);
    - ``mean = "linear"``: ``m(z) = mean of Y + z B``, ``B`` (k, d) the ridge regression of the
      centred outputs on the (centred) ``z``, penalty ``trend_ridge * M`` (universal kriging in
      spirit: far from the demonstrations the prediction follows their trend instead of falling
      back to their mean; the GP interpolates what the trend leaves).

    ``noise`` (relative to the signal variance) smooths the residual instead of interpolating
    it: OMPL demonstrations are near-optimal, not optimal, and their styles carry that noise.
    The variance is the latent function's, ``1 - k^T (K + noise I)^-1 k`` in [0, 1].

    Parameters
    ----------
    optimize : bool
        Fit the length scales by maximum marginal likelihood (else keep ``lengthscale``),
        bounded below by the median nearest-neighbour spacing of the training inputs.
    lengthscale : float
        Initial / fixed length scale in normalized input units (> 0).
    lengthscale_bounds : tuple of (float, float)
        Bounds of the fitted length scales (normalized units), ``0 < low < high``.
    jitter : float
        Relative diagonal jitter (> 0); raised tenfold (up to 1e-4) if Cholesky fails.
    duplicate_tolerance : float
        Two environments closer than this (normalized units) are duplicates, refused by
        :meth:`fit`.
    mean : str
        ``"constant"`` (default) or ``"linear"``.
    noise : float
        Relative noise variance on the diagonal, >= 0 (default 0: interpolating).
    trend_ridge : float
        Ridge penalty of the linear mean per demonstration, > 0.

    Attributes
    ----------
    lengthscales_ : np.ndarray, shape (k,)
        Fitted length scales in normalized units (after :meth:`fit`, as all of these).
    alpha_ : np.ndarray, shape (M, d)
        ``(K + noise I)^-1 (Y - m(Z))``.
    trend_ : np.ndarray, shape (k, d)
        ``B`` (zeros for the constant mean).

    Raises
    ------
    ValueError
        If an option is out of range or ``mean`` is unknown.
    """

    def __init__(
        self,
        optimize: bool = True,
        lengthscale: float = 1.0,
        lengthscale_bounds: tuple[float, float] = (0.05, 20.0),
        jitter: float = 1e-8,
        duplicate_tolerance: float = 1e-6,
        mean: str = "constant",
        noise: float = 0.0,
        trend_ridge: float = 1e-2,
    ) -> None:
        check_positive(lengthscale, "lengthscale")
        check_positive(jitter, "jitter")
        if mean not in ("constant", "linear"):
            raise ValueError(f"mean: expected 'constant' or 'linear', got {mean!r}")
        noise = non_negative_number(noise, "noise")
        check_positive(trend_ridge, "trend_ridge")
        self.mean = mean
        self.noise = noise
        self.trend_ridge = float(trend_ridge)
        low, high = lengthscale_bounds
        check_positive(low, "lengthscale_bounds[0]")
        if not high > low:
            raise ValueError("lengthscale_bounds: upper bound must exceed the lower one")
        self.optimize = bool(optimize)
        self.lengthscale = float(lengthscale)
        self.lengthscale_bounds = (float(low), float(high))
        self.jitter = float(jitter)
        self.duplicate_tolerance = float(duplicate_tolerance)

    # ----------------------------------------------------------------- kernel
    @staticmethod
    def _correlation(a: np.ndarray, b: np.ndarray, lengthscales: np.ndarray) -> np.ndarray:
        diff = (a[:, None, :] - b[None, :, :]) / lengthscales
        return np.exp(-0.5 * np.einsum("ijk,ijk->ij", diff, diff))

    def _factor(self, inputs: np.ndarray, lengthscales: np.ndarray) -> tuple:
        corr = self._correlation(inputs, inputs, lengthscales)
        jitter = self.jitter
        while True:
            try:
                return cho_factor(corr + (self.noise + jitter) * np.eye(len(corr)),
                                  lower=True), jitter
            except np.linalg.LinAlgError:
                jitter *= 10.0
                if jitter > 1e-4:
                    raise ValueError(
                        "env_params: the kernel matrix is singular (environments too close "
                        "together for the length scale); remove near-duplicate demonstrations"
                    ) from None

    def _neg_log_likelihood(self, log_lengthscales: np.ndarray, inputs: np.ndarray,
                            targets: np.ndarray) -> float:
        """Negative profile log marginal likelihood (signal variance profiled out)."""
        try:
            (chol, lower), _ = self._factor(inputs, np.exp(log_lengthscales))
        except ValueError:
            return 1e10
        n_samples, n_outputs = targets.shape
        solved = cho_solve((chol, lower), targets)
        quad = float(np.sum(targets * solved))
        signal_var = max(quad / (n_samples * n_outputs), 1e-300)
        log_det = 2.0 * float(np.sum(np.log(np.diag(chol))))
        return 0.5 * n_samples * n_outputs * np.log(signal_var) + 0.5 * n_outputs * log_det

    # ----------------------------------------------------------------- API
    def fit(self, env_params: np.ndarray, outputs: np.ndarray) -> GPRMapping:
        """Fit the normalization, the mean, the length scales and ``alpha``.

        Parameters
        ----------
        env_params : np.ndarray, shape (M, k)
            Environment parameters of the M training environments (a vector is one column).
        outputs : np.ndarray, shape (M, d)
            The outputs to map to, one row per environment (styles, durations, goals).

        Returns
        -------
        GPRMapping
            ``self``, fitted.

        Raises
        ------
        ValueError
            If an array is not finite, their row counts differ, or M < 2; also if two
            environments are duplicates or the kernel matrix stays singular with the largest
            jitter.
        """
        env_params, outputs = _check_training(env_params, outputs)
        self.input_norm_ = _Normalizer(env_params)
        inputs = self.input_norm_(env_params)
        distances = np.sqrt(((inputs[:, None, :] - inputs[None, :, :]) ** 2).sum(-1))
        distances[np.diag_indices_from(distances)] = np.inf
        i, j = np.unravel_index(np.argmin(distances), distances.shape)
        if distances[i, j] < self.duplicate_tolerance:
            raise ValueError(
                f"env_params: environments {min(i, j)} and {max(i, j)} are identical; the kernel "
                "matrix would be singular. Remove one of the two demonstrations."
            )
        self.output_mean_ = outputs.mean(axis=0)
        # One signal variance for all outputs (profiled out below): outputs that barely vary
        # then barely influence the length scales, instead of being amplified to unit variance.
        centered = outputs - self.output_mean_
        self.trend_ = np.zeros((inputs.shape[1], outputs.shape[1]))
        if self.mean == "linear":
            # z is centred (and constant columns are 0), so the unpenalized intercept is the
            # output mean itself; the ridge keeps a trend over few demonstrations tame
            gram = inputs.T @ inputs + self.trend_ridge * len(inputs) * np.eye(inputs.shape[1])
            self.trend_ = np.linalg.solve(gram, inputs.T @ centered)
            centered = centered - inputs @ self.trend_
        n_features = inputs.shape[1]
        lengthscales = np.full(n_features, self.lengthscale)
        if self.optimize:
            # A length scale shorter than the spacing of the demonstrations is not identifiable
            # from them and turns the map into spikes at the data: bound it below by the median
            # nearest-neighbour distance (normalized units).
            spacing = float(np.median(np.min(distances, axis=1)))
            low = max(self.lengthscale_bounds[0], min(spacing, self.lengthscale_bounds[1] / 2))
            # Nor is one much longer than the demonstrations' span: the likelihood is flat out
            # there (a few demonstrations lying nearly on a line), so round-off in the data
            # moved the optimum between 4 and 20 and with it every prediction far outside.
            span = np.ptp(inputs, axis=0)
            high = np.clip(2.0 * span, 2.0 * low, self.lengthscale_bounds[1])
            bounds = [(np.log(low), float(np.log(h))) for h in high]
            best = None
            for start in (1.0, 2.0, 4.0):
                result = minimize(
                    self._neg_log_likelihood,
                    np.full(n_features, np.log(max(start * low, low))),
                    args=(inputs, centered),
                    method="L-BFGS-B",
                    bounds=bounds,
                )
                if best is None or result.fun < best.fun:
                    best = result
            lengthscales = np.exp(best.x)
        self.lengthscales_ = lengthscales
        (chol, lower), self.jitter_ = self._factor(inputs, lengthscales)
        self.cholesky_ = chol
        self.train_inputs_ = inputs
        self.alpha_ = cho_solve((chol, lower), centered)  # (M, d)
        return self

    @property
    def n_features(self) -> int:
        return int(self.train_inputs_.shape[1])

    def predict(self, env_params: object) -> Prediction:
        """Mean outputs and normalized predictive variance at ``env_params`` (thesis eq. (3.6)).

        Parameters
        ----------
        env_params : array_like, shape (k,) or (B, k)
            One environment's parameters, or B of them.

        Returns
        -------
        Prediction
            ``mean`` (d,) and a float ``variance`` for one environment, (B, d) and (B,) for B.

        Raises
        ------
        ValueError
            If ``env_params`` is not finite or does not have k parameters per environment.
        """
        query, single = _query(env_params, self.n_features)
        inputs = self.input_norm_(query)
        cross = self._correlation(inputs, self.train_inputs_, self.lengthscales_)  # (B, M)
        mean = self.output_mean_ + inputs @ self.trend_ + cross @ self.alpha_
        half = solve_triangular(self.cholesky_, cross.T, lower=True)  # (M, B)
        variance = np.clip(1.0 - np.sum(half**2, axis=0), 0.0, 1.0)
        return Prediction(mean[0], float(variance[0])) if single else Prediction(mean, variance)

    def predict_mean(self, env_params: np.ndarray) -> np.ndarray:
        """Fast path for one environment: the mean only, no checks at all.

        Parameters
        ----------
        env_params : np.ndarray, shape (k,)
            One environment's parameters, finite (not checked).

        Returns
        -------
        np.ndarray, shape (d,)
            The mean of :meth:`predict`.
        """
        inputs = (env_params - self.input_norm_.mean) / self.input_norm_.scale
        diff = (self.train_inputs_ - inputs) / self.lengthscales_
        cross = np.exp(-0.5 * np.einsum("ij,ij->i", diff, diff))
        return self.output_mean_ + inputs @ self.trend_ + cross @ self.alpha_

    def to_arrays(self) -> dict[str, np.ndarray]:
        """The fitted mapping as named arrays (for a model file).

        Returns
        -------
        dict of str to np.ndarray
            ``input_mean``, ``input_scale``, ``output_mean``, ``lengthscales``, ``train_inputs``,
            ``alpha``, ``cholesky``; ``trend`` only for the linear mean, ``noise`` only when > 0.
        """
        arrays = {
            "input_mean": self.input_norm_.mean,
            "input_scale": self.input_norm_.scale,
            "output_mean": self.output_mean_,
            "lengthscales": self.lengthscales_,
            "train_inputs": self.train_inputs_,
            "alpha": self.alpha_,
            "cholesky": self.cholesky_,
        }
        # only when used: a constant-mean, interpolating GPR writes the files it always wrote
        if self.mean == "linear":
            arrays["trend"] = self.trend_
        if self.noise > 0.0:
            arrays["noise"] = np.array(self.noise)
        return arrays

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray]) -> GPRMapping:
        """Inverse of :meth:`to_arrays` (ready to predict, not to refit).

        Parameters
        ----------
        arrays : dict of str to np.ndarray
            The arrays :meth:`to_arrays` wrote; without ``trend`` the mean is constant, without
            ``noise`` the noise is 0 (files written before the two options).

        Returns
        -------
        GPRMapping
            The fitted mapping.

        Raises
        ------
        ValueError
            If the arrays' shapes do not fit together.
        """
        mapping = cls(optimize=False)
        norm = _Normalizer(np.zeros((2, 1)))
        norm.mean = np.asarray(arrays["input_mean"], dtype=float)
        norm.scale = np.asarray(arrays["input_scale"], dtype=float)
        mapping.input_norm_ = norm
        mapping.output_mean_ = np.asarray(arrays["output_mean"], dtype=float)
        mapping.lengthscales_ = np.asarray(arrays["lengthscales"], dtype=float)
        mapping.train_inputs_ = np.asarray(arrays["train_inputs"], dtype=float)
        mapping.alpha_ = np.asarray(arrays["alpha"], dtype=float)
        mapping.cholesky_ = np.asarray(arrays["cholesky"], dtype=float)
        n_train = mapping.train_inputs_.shape[0]
        if mapping.alpha_.shape[0] != n_train or mapping.cholesky_.shape != (n_train, n_train):
            raise ValueError("GPR arrays: inconsistent shapes")
        # model files from before the linear mean and the noise: constant mean, interpolating
        shape = (mapping.train_inputs_.shape[1], mapping.alpha_.shape[1])
        mapping.trend_ = np.asarray(arrays.get("trend", np.zeros(shape)), dtype=float)
        if mapping.trend_.shape != shape:
            raise ValueError(f"GPR arrays: trend has shape {mapping.trend_.shape}, expected "
                             f"{shape}")
        mapping.noise = float(arrays.get("noise", 0.0))
        mapping.mean = "linear" if "trend" in arrays else "constant"
        return mapping


class LinearMapping:
    """Least-squares affine map ``outputs = [env_params, 1] beta`` (thesis's linear baseline).

    Inputs are normalized as :class:`GPRMapping`'s; no variance.
    """

    def fit(self, env_params: np.ndarray, outputs: np.ndarray) -> LinearMapping:
        """Fit ``beta`` by least squares.

        Parameters
        ----------
        env_params : np.ndarray, shape (M, k)
            Environment parameters of the M training environments (a vector is one column).
        outputs : np.ndarray, shape (M, d)
            The outputs to map to, one row per environment (styles, durations, goals).

        Returns
        -------
        LinearMapping
            ``self``, fitted.

        Raises
        ------
        ValueError
            If an array is not finite, their row counts differ, or M < 2.
        """
        env_params, outputs = _check_training(env_params, outputs)
        self.input_norm_ = _Normalizer(env_params)
        design = np.column_stack([self.input_norm_(env_params), np.ones(len(env_params))])
        self.coefficients_ = np.linalg.lstsq(design, outputs, rcond=None)[0]
        self.n_features_ = env_params.shape[1]
        return self

    def predict(self, env_params: object) -> Prediction:
        """The affine map at ``env_params``.

        Parameters
        ----------
        env_params : array_like, shape (k,) or (B, k)
            One environment's parameters, or B of them.

        Returns
        -------
        Prediction
            ``mean`` (d,) or (B, d); ``variance`` None.

        Raises
        ------
        ValueError
            If ``env_params`` is not finite or does not have k parameters per environment.
        """
        query, single = _query(env_params, self.n_features_)
        design = np.column_stack([self.input_norm_(query), np.ones(len(query))])
        mean = design @ self.coefficients_
        return Prediction(mean[0] if single else mean, None)


class LWRMapping:
    """Locally weighted linear regression with a Gaussian weight (the thesis's LWR baseline).

    Parameters
    ----------
    bandwidth : float
        Standard deviation of the Gaussian weight, in normalized input units (> 0).
    ridge : float
        Diagonal regularization of each local solve, relative to ``1 + trace`` of its Gram
        matrix.

    Raises
    ------
    ValueError
        If ``bandwidth`` is not a finite number > 0.
    """

    def __init__(self, bandwidth: float = 0.5, ridge: float = 1e-8) -> None:
        check_positive(bandwidth, "bandwidth")
        self.bandwidth = float(bandwidth)
        self.ridge = float(ridge)

    def fit(self, env_params: np.ndarray, outputs: np.ndarray) -> LWRMapping:
        """Store the normalized training data (the regression is local to each query).

        Parameters
        ----------
        env_params : np.ndarray, shape (M, k)
            Environment parameters of the M training environments (a vector is one column).
        outputs : np.ndarray, shape (M, d)
            The outputs to map to, one row per environment (styles, durations, goals).

        Returns
        -------
        LWRMapping
            ``self``, fitted.

        Raises
        ------
        ValueError
            If an array is not finite, their row counts differ, or M < 2.
        """
        env_params, outputs = _check_training(env_params, outputs)
        self.input_norm_ = _Normalizer(env_params)
        self.train_inputs_ = self.input_norm_(env_params)
        self.train_outputs_ = outputs
        return self

    def predict(self, env_params: object) -> Prediction:
        """The local affine fit's value at each query.

        Parameters
        ----------
        env_params : array_like, shape (k,) or (B, k)
            One environment's parameters, or B of them.

        Returns
        -------
        Prediction
            ``mean`` (d,) or (B, d); ``variance`` None.

        Raises
        ------
        ValueError
            If ``env_params`` is not finite or does not have k parameters per environment.
        """
        query, single = _query(env_params, self.train_inputs_.shape[1])
        inputs = self.input_norm_(query)
        means = []
        for point in inputs:
            offsets = self.train_inputs_ - point
            weights = np.exp(-0.5 * np.sum(offsets**2, axis=1) / self.bandwidth**2)
            design = np.column_stack([np.ones(len(offsets)), offsets])
            gram = design.T @ (weights[:, None] * design)
            gram[np.diag_indices_from(gram)] += self.ridge * (1.0 + np.trace(gram))
            beta = np.linalg.solve(gram, design.T @ (weights[:, None] * self.train_outputs_))
            means.append(beta[0])
        mean = np.array(means)
        return Prediction(mean[0] if single else mean, None)


def make_mapping(kind: str, **gpr_options: Any) -> GPRMapping | LinearMapping | LWRMapping:
    """A mapping by name.

    Parameters
    ----------
    kind : str
        ``"gpr"``, ``"linear"`` or ``"lwr"``.
    **gpr_options : Any
        :class:`GPRMapping`'s keywords (e.g. ``mean="linear", noise=0.01``); only for ``"gpr"``.

    Returns
    -------
    GPRMapping or LinearMapping or LWRMapping
        The unfitted mapping.

    Raises
    ------
    ValueError
        If ``kind`` is unknown or options are given for another kind than ``"gpr"``.
    """
    if kind == "gpr":
        return GPRMapping(**gpr_options)
    if gpr_options:
        raise ValueError(f"mapping: options {sorted(gpr_options)} are for 'gpr', not {kind!r}")
    if kind == "linear":
        return LinearMapping()
    if kind == "lwr":
        return LWRMapping()
    raise ValueError(f"mapping: expected 'gpr', 'linear' or 'lwr', got {kind!r}")
