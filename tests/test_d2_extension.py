"""The wrist centre over the whole range of motion (misalign.d2.extension): every d2 law
continued beyond its domain without a jump in value or slope, and bounded."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from misalign.d2 import (
    PolynomialD2,
    RationalD2,
    TwoRowD2,
    evaluate_d2,
    extended_d2,
    extension_bound_mm,
    model_domain,
)
from misalign.d2.regions import gradient_mm_per_rad

r = np.radians


def _fitted_rational():
    """A rational law fitted to samples of the published one over the protocol."""
    rng = np.random.default_rng(4)
    rud, fe = r(rng.uniform(-5, 12, 400)), r(rng.uniform(-10, 30, 400))
    truth = RationalD2.published_extension_positive()
    d2 = truth(rud, fe) + rng.normal(scale=0.3, size=rud.size)
    return RationalD2.fit(rud, fe, d2).model


def _fitted_polynomial():
    rng = np.random.default_rng(5)
    rud, fe = r(rng.uniform(-8, 20, 300)), r(rng.uniform(-30, 40, 300))
    d2 = 18.0 - 0.9 * np.degrees(rud) * 0.1 - 0.05 * np.degrees(fe) + rng.normal(0, 0.2, 300)
    return PolynomialD2.fit(rud, fe, d2).model


MODELS = {
    "published": RationalD2.published_extension_positive,
    "printed": RationalD2.published,
    "fitted-rational": _fitted_rational,
    "fitted-polynomial": _fitted_polynomial,
    "two-row": TwoRowD2,
}


# The fitted rational law costs seconds to fit: the fast loop checks the rational family's
# extension on the published laws and a fitted domain on the fitted polynomial.
@pytest.fixture(
    scope="module",
    params=[
        pytest.param(name, marks=pytest.mark.slow) if name == "fitted-rational" else name
        for name in MODELS
    ],
)
def model(request):
    return MODELS[request.param]()


def _max_slope_inside_mm_per_deg(model, domain):
    """The largest |grad d2| of the law over a fine grid inside its domain."""
    f0, f1 = domain.fe_range_deg
    fe = np.linspace(f0, f1, 161)
    lo, hi = domain.rud_interval_deg(fe)
    u = np.linspace(0.0, 1.0, 81)
    rud = lo[:, None] + (hi - lo)[:, None] * u[None, :]
    fe = np.broadcast_to(fe[:, None], rud.shape)
    g_rud, g_fe = gradient_mm_per_rad(model, r(rud), r(fe))
    return float(np.hypot(g_rud, g_fe).max()) * math.pi / 180.0


def _crossing_paths(domain):
    """Dense straight paths (deg) that cross the boundary: RUD sweeps at several FE
    (both edges, the published law's notch near extension included), FE sweeps past
    both ends, and diagonals through the corners."""
    f0, f1 = domain.fe_range_deg
    paths = []
    for fe in np.linspace(f0 + 0.05, f1 - 0.05, 9):
        lo, hi = (float(v) for v in domain.rud_interval_deg(fe))
        rud = np.linspace(lo - 15.0, hi + 15.0, 6001)
        paths.append((rud, np.full(rud.size, fe)))
    lo0, hi0 = (float(v) for v in domain.rud_interval_deg(0.5 * (f0 + f1)))
    for rud in np.linspace(lo0 + 0.5, hi0 - 0.5, 5):
        fe = np.linspace(f0 - 25.0, f1 + 25.0, 6001)
        paths.append((np.full(fe.size, rud), fe))
    t = np.linspace(-1.0, 1.0, 6001)
    for fe_end, sign in ((f0, -1.0), (f1, 1.0)):
        lo, hi = (float(v) for v in domain.rud_interval_deg(fe_end))
        for rud_end in (lo, hi):
            paths.append(
                (rud_end + 12.0 * t * np.sign(rud_end - 0.5 * (lo + hi)), fe_end + 12.0 * t * sign)
            )
    return paths


def test_no_jump_in_d2_or_its_slope_across_the_boundary(model):
    domain = model_domain(model)
    slope = _max_slope_inside_mm_per_deg(model, domain)
    for rud_deg, fe_deg in _crossing_paths(domain):
        d2, *_ = extended_d2(model, domain, r(rud_deg), r(fe_deg))
        step_deg = np.hypot(np.diff(rud_deg), np.diff(fe_deg))
        finite_difference = np.abs(np.diff(d2)) / step_deg
        # Bounded by the law's own steepest slope inside its domain times sqrt(2), how
        # much faster than the sample its projection can move along a 1 deg/deg edge
        # (1.5: that and the grid's 2 % on the slope); a jump of even 0.1 mm over
        # these ~0.01 deg steps would read ~10 mm/deg.
        assert finite_difference.max() <= 1.5 * slope + 1e-9
        # Slope continuity: where the path leaves the domain, the slopes two steps
        # either side agree to what the law's curvature changes them by over four steps
        # (a kink would show as a jump of order the slope itself).
        inside = domain.contains(r(rud_deg), r(fe_deg))
        exits = np.flatnonzero(inside[:-1] != inside[1:])
        signed = np.diff(d2) / step_deg
        for k in exits:
            if 2 <= k < signed.size - 3:
                assert abs(signed[k + 2] - signed[k - 2]) <= 0.1 * slope + 0.02


def test_inside_the_domain_the_law_is_itself_bit_for_bit(model):
    domain = model_domain(model)
    rng = np.random.default_rng(8)
    fe = rng.uniform(*domain.fe_range_deg, 2000)
    lo, hi = domain.rud_interval_deg(fe)
    rud = lo + (hi - lo) * rng.uniform(0.0, 1.0, fe.size)
    d2, rud_b, fe_b, increment = extended_d2(model, domain, r(rud), r(fe))
    np.testing.assert_array_equal(d2, model(r(rud), r(fe)))
    assert not increment.any()


def test_outside_d2_stays_within_its_bound_of_the_boundary_value(model):
    domain = model_domain(model)
    R, F = np.meshgrid(np.linspace(-90, 90, 181), np.linspace(-120, 120, 241))
    d2, rud_b, fe_b, increment = extended_d2(model, domain, r(R), r(F))
    slope = _max_slope_inside_mm_per_deg(model, domain)
    # slope * c / e, with 2 % for the grid the slope was taken on.
    assert np.all(np.abs(increment) <= 1.02 * extension_bound_mm(slope))
    far = np.hypot(np.degrees(rud_b) - R, np.degrees(fe_b) - F) > 40.0
    assert np.all(np.abs(increment[far]) < 1e-6 * extension_bound_mm(slope) + 1e-12)
    np.testing.assert_allclose(d2, model(rud_b, fe_b) + increment, rtol=0, atol=1e-12)
    assert np.all(np.isfinite(d2))


@pytest.mark.slow
@settings(max_examples=60, deadline=None)
@given(st.floats(-80, 80), st.floats(-100, 100), st.floats(-1, 1), st.floats(-1, 1))
def test_the_published_extension_is_lipschitz_everywhere(rud_deg, fe_deg, d_rud, d_fe):
    """Anywhere in the plane (not only on chosen paths): moving a sample by h deg moves
    d2 by at most sqrt(2) times the law's steepest slope in its domain times h."""
    model = RationalD2.published_extension_positive()
    domain = model.domain
    h = 1e-2
    a = extended_d2(model, domain, r(np.array([rud_deg])), r(np.array([fe_deg])))[0]
    b = extended_d2(
        model, domain, r(np.array([rud_deg + h * d_rud])), r(np.array([fe_deg + h * d_fe]))
    )[0]
    # 4.05 mm/deg: the conditioning's gradient cap on its 0.1 deg node spacing.
    assert abs(float(b[0] - a[0])) <= math.sqrt(2) * 4.05 * h * math.hypot(d_rud, d_fe) + 1e-9


def test_a_recording_far_outside_the_protocol_gets_a_smooth_bounded_centre():
    """Real-shaped motion (FE -55..57, RUD -35..45 deg) under each policy: the extension
    and the projection never jump between 100 Hz samples; the nearest-point clamp of a
    non-convex domain did (5.9-8.2 mm per sample on real recordings)."""
    model = RationalD2.published_extension_positive()
    t = np.arange(0.0, 60.0, 0.01)
    fe = r(56.0 * np.sin(2 * np.pi * 0.21 * t))
    rud = r(5.0 + 40.0 * np.sin(2 * np.pi * 0.13 * t + 0.4))
    extended = evaluate_d2(model, rud, fe)
    assert extended.policy == "extend" and extended.fraction_outside > 0.5
    clamped = evaluate_d2(model, rud, fe, policy="clamp")
    step_deg = np.hypot(np.diff(np.degrees(rud)), np.diff(np.degrees(fe)))
    for evaluation in (extended, clamped):
        # sqrt(2) x the law's 4.05 mm/deg cap x each sample's step (~0.8 deg at most).
        assert np.all(np.abs(np.diff(evaluation.d2_mm)) <= math.sqrt(2) * 4.05 * step_deg)
    assert np.all(np.abs(extended.extension_mm) <= extension_bound_mm(4.05))
    assert extended.summary()["max_extension_mm"] > 0.5
    inside = ~extended.outside_domain
    np.testing.assert_array_equal(extended.d2_mm[inside], model(rud[inside], fe[inside]))


def test_the_extension_broadcasts_its_angles():
    model = RationalD2.published_extension_positive()
    domain = model.domain
    d2, *_ = extended_d2(model, domain, r(20.0), r(np.array([0.0, 50.0])))
    assert d2.shape == (2,)
    d2, *_ = extended_d2(model, domain, r(np.array([[20.0], [-5.0]])), r(np.array([0.0, 50.0])))
    assert d2.shape == (2, 2)
