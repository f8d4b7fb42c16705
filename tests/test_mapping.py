"""Mapping functions: GPR interpolation and variance, baselines, bad input."""

import numpy as np
import pytest

from pdmp._mapping import GPRMapping, LinearMapping, LWRMapping, make_mapping


@pytest.fixture
def data():
    rng = np.random.default_rng(4)
    env = rng.uniform(-1, 1, size=(12, 3))
    out = np.column_stack([np.sin(2 * env[:, 0]) + env[:, 1] ** 2, env[:, 2] * env[:, 0]])
    return env, out


def test_gpr_interpolates_its_training_points(data):
    env, out = data
    gp = GPRMapping().fit(env, out)
    prediction = gp.predict(env)
    assert np.abs(prediction.mean - out).max() < 1e-5
    assert np.all(prediction.variance < 1e-4)
    assert np.allclose(gp.predict_mean(env[3]), out[3], atol=1e-5)


def test_gpr_variance_grows_away_from_the_data(data):
    env, out = data
    gp = GPRMapping().fit(env, out)
    direction = np.array([1.0, 0.5, -0.3])
    variances = [gp.predict(env[0] + d * direction).variance for d in (0.0, 0.5, 2.0, 10.0)]
    assert variances == sorted(variances)
    assert variances[0] < 1e-4
    assert variances[-1] > 0.99


def test_gpr_rejects_duplicates_nan_and_wrong_sizes(data):
    env, out = data
    with pytest.raises(ValueError, match="environments 2 and 5 are identical"):
        dup = env.copy()
        dup[5] = dup[2]
        GPRMapping().fit(dup, out)
    gp = GPRMapping().fit(env, out)
    with pytest.raises(ValueError, match="NaN"):
        gp.predict(np.array([0.0, np.nan, 0.0]))
    with pytest.raises(ValueError, match="inf"):
        gp.predict(np.array([0.0, np.inf, 0.0]))
    with pytest.raises(ValueError, match="expected 3 environment parameters"):
        gp.predict(np.zeros(2))
    with pytest.raises(ValueError, match="at least 2"):
        GPRMapping().fit(env[:1], out[:1])


def test_linear_and_lwr_baselines_are_not_interpolating(data):
    env, out = data
    linear = LinearMapping().fit(env, out)
    lwr = LWRMapping(bandwidth=0.8).fit(env, out)
    assert linear.predict(env).variance is None
    # the thesis's point (Fig. 3.2): neither gives zero empirical error on a nonlinear map
    assert np.abs(linear.predict(env).mean - out).max() > 0.05
    assert np.abs(lwr.predict(env).mean - out).max() > 1e-3
    # LWR is exact on an affine map
    affine = env @ np.array([[1.0], [2.0], [-1.0]]) + 0.5
    assert np.allclose(LWRMapping().fit(env, affine).predict(env).mean, affine, atol=1e-6)


def test_make_mapping_by_name():
    assert isinstance(make_mapping("gpr"), GPRMapping)
    with pytest.raises(ValueError, match="mapping"):
        make_mapping("svm")


def test_gpr_linear_mean_follows_the_trend_far_from_the_data(data):
    """Away from the demonstrations the constant mean falls back to their mean; the linear mean
    keeps their trend (a plane is extrapolated almost exactly)."""
    env, _ = data
    plane = env @ np.array([[1.5], [-2.0], [0.5]]) + 0.3
    far = np.array([[3.0, -2.5, 2.0]])
    truth = (far @ np.array([[1.5], [-2.0], [0.5]]) + 0.3)[0, 0]
    constant = GPRMapping().fit(env, plane).predict(far).mean[0, 0]
    linear_gp = GPRMapping(mean="linear", trend_ridge=1e-6).fit(env, plane)
    assert abs(linear_gp.predict(far).mean[0, 0] - truth) < 0.01 * abs(truth)
    assert abs(constant - truth) > 0.3 * abs(truth)  # 40 % short here
    # near the data it still interpolates, and the fast path agrees with predict()
    assert np.abs(linear_gp.predict(env).mean - plane).max() < 1e-5
    np.testing.assert_allclose(linear_gp.predict_mean(far[0]), linear_gp.predict(far).mean[0],
                               rtol=1e-12, atol=1e-12)
    assert linear_gp.trend_.shape == (3, 1)


def test_gpr_noise_smooths_instead_of_interpolating(data):
    env, out = data
    exact = GPRMapping().fit(env, out)
    smooth = GPRMapping(noise=0.01).fit(env, out)
    residual = np.abs(smooth.predict(env).mean - out).max()
    assert residual > 1e-3 > np.abs(exact.predict(env).mean - out).max()
    # the latent variance at a demonstration: no longer 0, still small
    assert 1e-4 < smooth.predict(env[0]).variance < 0.05
    # the constant-mean interpolating GPR is the default and its arrays are what they were
    assert set(exact.to_arrays()) == {"input_mean", "input_scale", "output_mean", "lengthscales",
                                      "train_inputs", "alpha", "cholesky"}
    assert np.array_equal(exact.trend_, np.zeros((3, 2)))


def test_gpr_arrays_round_trip_with_trend_and_noise_and_old_files_load(data):
    env, out = data
    fitted = GPRMapping(mean="linear", noise=0.01).fit(env, out)
    arrays = fitted.to_arrays()
    assert {"trend", "noise"} <= set(arrays)
    loaded = GPRMapping.from_arrays(arrays)
    query = env[:4] + 0.3
    np.testing.assert_allclose(loaded.predict(query).mean, fitted.predict(query).mean,
                               rtol=1e-12, atol=1e-12)
    assert loaded.mean == "linear" and loaded.noise == 0.01
    old = GPRMapping().fit(env, out).to_arrays()  # a file from before: no trend, no noise
    assert GPRMapping.from_arrays(old).mean == "constant"
    with pytest.raises(ValueError, match="trend has shape"):
        GPRMapping.from_arrays({**arrays, "trend": np.zeros((2, 2))})


def test_gpr_options_are_checked():
    with pytest.raises(ValueError, match="mean: expected 'constant' or 'linear'"):
        GPRMapping(mean="quadratic")
    with pytest.raises(ValueError, match=r"^noise: must be >= 0, got -0.1$"):
        GPRMapping(noise=-0.1)
    for bad in (float("nan"), True, "0.01"):
        with pytest.raises(ValueError, match=r"^noise: must be a finite number, got "):
            GPRMapping(noise=bad)
    assert GPRMapping(noise=np.float64(0.01)).noise == 0.01  # a numpy number is a number
    assert type(GPRMapping(noise=np.float32(0.5)).noise) is float
    with pytest.raises(ValueError, match="trend_ridge"):
        GPRMapping(trend_ridge=0.0)
    assert make_mapping("gpr", mean="linear", noise=0.01).noise == 0.01
    with pytest.raises(ValueError, match="options \\['noise'\\] are for 'gpr', not 'linear'"):
        make_mapping("linear", noise=0.01)
