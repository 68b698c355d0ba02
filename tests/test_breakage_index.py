"""The JKMRC breakage index t_n, the specific comminution energy and the t10 fit (docs/breakage.md)."""

import math

import numpy as np
import pytest
from test_summary_figures import make_fragments, make_run  # tests/ is on sys.path (pytest's prepend mode)

from cdem.io import open_cdem_dataset
from cdem.post.fragments import BREAKAGE_N, POST_QUANTITIES, breakage_index, specific_comminution_energy
from cdem.post.summary import build_summary, fit_t10, summary_table, t10_model, write_summary

MM = 1e-3


# ---------------------------------------------------------------- t_n of hand-made fragments


def test_breakage_index_hand_made_fragments():
    # a 10 mm particle broken into pieces of 6, 4, 2, 0.8, 0.3, 0.15, 0.1 mm holding
    # 40, 20, 15, 10, 8, 5, 2 % of the mass. Passing sizes 10/n mm:
    #   t2  (5 mm):     4 + 2 + 0.8 + 0.3 + 0.15 + 0.1 mm -> 20 + 15 + 10 + 8 + 5 + 2 = 60 %
    #   t4  (2.5 mm):   2 ... 0.1 mm                       -> 40 %
    #   t10 (1 mm):     0.8 ... 0.1 mm                     -> 25 %
    #   t25 (0.4 mm):   0.3, 0.15, 0.1 mm                  -> 15 %
    #   t50 (0.2 mm):   0.15, 0.1 mm                       -> 7 %
    #   t75 (0.133 mm): 0.1 mm                             -> 2 %
    size = np.array([6.0, 4.0, 2.0, 0.8, 0.3, 0.15, 0.1]) * MM
    mass = np.array([40.0, 20.0, 15.0, 10.0, 8.0, 5.0, 2.0]) * 1e-5  # kg; only the shares count
    assert BREAKAGE_N == (2, 4, 10, 25, 50, 75)
    np.testing.assert_allclose(breakage_index(size, mass, 10 * MM), [60, 40, 25, 15, 7, 2], rtol=1e-12)
    # the order of the fragments does not matter; other n
    perm = np.random.default_rng(0).permutation(size.size)
    np.testing.assert_allclose(breakage_index(size[perm], mass[perm], 10 * MM, n=[1, 10]), [100, 25], rtol=1e-12)


def test_breakage_index_edge_cases():
    # an unbroken sphere passes nothing finer than itself
    np.testing.assert_array_equal(breakage_index([10 * MM], [1.0], 10 * MM), np.zeros(6))
    # a fragment of exactly the passing size passes (size <= initial size / n)
    assert breakage_index([1 * MM, 5 * MM], [1.0, 3.0], 10 * MM, n=[2])[0] == 100.0
    assert np.all(np.isnan(breakage_index([1 * MM], [0.0], 10 * MM)))
    assert np.all(np.isnan(breakage_index([1 * MM], [1.0], 0.0)))


def test_specific_comminution_energy():
    # E_cs = v^2 / 2 in J/kg over 3600 J/kg per kWh/t
    assert specific_comminution_energy(100.0) == pytest.approx(1.389, abs=5e-4)
    assert specific_comminution_energy(100.0) == pytest.approx(5000.0 / 3600.0, rel=1e-15)
    # the paper's span, 25-150 m/s: 0.087-3.1 kWh/t
    np.testing.assert_allclose(specific_comminution_energy([25.0, 150.0]), [0.0868, 3.125], atol=5e-4)


# ---------------------------------------------------------------- the fit


E_CS = specific_comminution_energy(np.array([25.0, 50.0, 75.0, 100.0, 125.0, 150.0]))


def test_fit_recovers_known_parameters():
    t10 = t10_model(E_CS, 45.0, 1.2)
    fit = fit_t10(E_CS, t10)
    assert fit["status"] == "ok" and fit["points"] == 6
    assert fit["A"] == pytest.approx(45.0, rel=1e-8)
    assert fit["b"] == pytest.approx(1.2, rel=1e-8)
    assert fit["A_standard_error"] < 1e-6 and fit["b_standard_error"] < 1e-6  # exact data


def test_fit_with_noise_over_ensemble_members():
    """Five members per velocity, pooled: the estimate is within its standard errors."""
    rng = np.random.default_rng(4)
    a_true, b_true, noise = 55.0, 0.7, 1.0
    e = np.tile(E_CS, 5)
    t10 = t10_model(e, a_true, b_true) + rng.normal(0.0, noise, e.size)
    fit = fit_t10(e, t10)
    assert fit["status"] == "ok" and fit["points"] == 30
    assert abs(fit["A"] - a_true) < 3 * fit["A_standard_error"]
    assert abs(fit["b"] - b_true) < 3 * fit["b_standard_error"]
    # the errors are of the size the noise implies (not zero, not huge)
    assert 0.2 < fit["A_standard_error"] < 5.0 and 0.005 < fit["b_standard_error"] < 0.2
    # NaN points are dropped
    with_nan = fit_t10(np.r_[e, 1.0], np.r_[t10, np.nan])
    assert with_nan["points"] == 30 and with_nan["A"] == pytest.approx(fit["A"], rel=1e-10)


@pytest.mark.parametrize(
    ("e_cs", "t10", "reason"),
    [
        (E_CS[:2], [3.0, 9.0], "too few points"),
        ([1.0, 1.0, 1.0], [3.0, 4.0, 5.0], "too few points"),  # one energy
        (E_CS, np.zeros(6), "no breakage"),
        (E_CS, 0.9 * E_CS, "linearly"),  # still linear in E_cs: A and b not separable
        (E_CS, 0.9 * E_CS + 0.02 * E_CS**2, "not physical"),  # convex: the optimum runs off to A -> infinity
    ],
)
def test_fit_without_an_answer_says_why(e_cs, t10, reason):
    fit = fit_t10(e_cs, t10)
    assert fit["status"] != "ok"
    assert reason in fit["status"], fit["status"]
    for key in ("A", "b", "A_standard_error", "b_standard_error"):
        assert math.isnan(fit[key]), key


# ---------------------------------------------------------------- the summary


def _study(tmp_path, velocities, a=40.0, b=0.8):
    """Runs and fragments whose t10 follows t10 = a (1 - exp(-b E_cs)) exactly."""
    runs, frags = [], []
    for v in velocities:
        share = t10_model(specific_comminution_energy(v), a, b) / 100  # mass share below 1 mm
        sieve = (np.array([0.3, 0.8, 6.0, 8.0]) * MM, np.array([share, share, 1 - share, 1 - share]) / 2 * 1.6755e-3)
        runs.append(make_run(tmp_path / f"run_v{v}.nc", v))
        frags.append(make_fragments(tmp_path / f"frag_v{v}.nc", v, sieve=sieve))
    return runs, frags


def test_summary_breakage_index_and_fit(tmp_path):
    runs, frags = _study(tmp_path, [150, 25, 75, 100])
    out = write_summary(runs, frags, tmp_path / "summary.nc", tmp_path / "summary.csv")
    ds = open_cdem_dataset(out, "summary")
    v = ds["impact_velocity"].values
    e = v**2 / 2 / 3600
    np.testing.assert_allclose(ds["specific_comminution_energy"].values, e, rtol=1e-12)
    np.testing.assert_allclose(ds["t10"].values, t10_model(e, 40.0, 0.8), rtol=1e-10)
    np.testing.assert_allclose(ds["breakage_index"].sel(breakage_n=10).values, ds["t10"].values)
    # 0.3 and 0.8 mm pass 1/10 and 1/4 and 1/2 of 10 mm, 0.3 mm passes 1/25 (0.4 mm)
    np.testing.assert_allclose(ds["breakage_index"].sel(breakage_n=25).values, ds["t10"].values / 2, rtol=1e-10)
    np.testing.assert_allclose(ds["breakage_index"].sel(breakage_n=50).values, 0.0)
    assert str(ds["t10_fit_status"].values) == "ok"
    assert int(ds["t10_fit_points"]) == 4
    assert float(ds["t10_fit_A"]) == pytest.approx(40.0, rel=1e-6)
    assert float(ds["t10_fit_b"]) == pytest.approx(0.8, rel=1e-6)
    for name in (
        "breakage_index",
        "t10",
        "specific_comminution_energy",
        "initial_size",
        "t10_fit_A",
        "t10_fit_b",
        "t10_fit_A_standard_error",
        "t10_fit_b_standard_error",
        "t10_fit_points",
    ):
        assert (ds[name].attrs["units"], ds[name].attrs["long_name"]) == POST_QUANTITIES[name], name
    assert ds["breakage_n"].attrs["units"] == "1" and ds["breakage_n"].attrs["long_name"]
    assert "sieve size" in ds["breakage_index"].attrs["comment"]
    assert ds["t10_fit_status"].attrs["long_name"]
    table = summary_table(ds)
    np.testing.assert_allclose(table["t10 (%)"], ds["t10"].values)
    np.testing.assert_allclose(table["specific_comminution_energy (kWh/t)"], e)
    assert "t10 (%)" in (tmp_path / "summary.csv").read_text().splitlines()[0]


def test_summary_with_too_few_velocities_records_why(tmp_path):
    runs, frags = _study(tmp_path, [50, 100])
    ds = build_summary(runs, frags)
    assert str(ds["t10_fit_status"].values).startswith("too few points")
    assert math.isnan(float(ds["t10_fit_A"])) and math.isnan(float(ds["t10_fit_b_standard_error"]))
    assert int(ds["t10_fit_points"]) == 2


# ---------------------------------------------------------------- the figure


def test_fig_breakage_index(tmp_path):
    """The t10 figure: data per velocity, the fit in the legend, the t-family; the reason where no fit."""
    from cdem.plot.figures import fig_breakage_index

    velocities = [25, 50, 75, 100, 150]
    runs, frags = _study(tmp_path, velocities)
    summary = build_summary(runs, frags)
    fig = fig_breakage_index(summary)
    left, right = fig.axes[:2]
    assert "kWh/t" in left.get_xlabel() and "%" in left.get_ylabel()
    assert "%" in right.get_xlabel() and "%" in right.get_ylabel()
    texts = [t.get_text() for t in left.get_legend().get_texts()]
    assert any("A = 40 ± " in t and "b = 0.8 ± " in t for t in texts), texts
    assert sum(t.endswith("m/s") for t in texts) == len(velocities)
    labels = [t.get_text() for t in right.get_legend().get_texts()]
    assert labels[:5] == ["$t_{2}$", "$t_{4}$", "$t_{25}$", "$t_{50}$", "$t_{75}$"]
    fig = fig_breakage_index(build_summary(runs[:2], frags[:2]))
    assert any("too few points" in t.get_text() for t in fig.axes[0].texts)
    assert fig.axes[0].get_legend() is not None  # the velocities still have their entries
