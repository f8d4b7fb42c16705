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
