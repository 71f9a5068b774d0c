"""Models of d2, the wrist rotation centre's distance along the forearm axis X0 (mm).

Yu & Xu's improved wrist model lets the rotation centre slide along X0 by d2 (Table
I's prismatic joint) and fit d2 as a rational function of the wrist angles, eq.
(fit_z). This module puts every d2 model behind one interface, ``D2Model``:

    model(rud_rad, fe_rad) -> d2_mm     (numpy broadcasting; rud = beta3, ulnar
                                         positive; fe = beta4, flexion positive)
    model.name, model.to_dict(), d2_model_from_dict(d)

Models:

* ``RationalD2`` -- eq. (fit_z), eleven coefficients, guarded against its poles, with
  two fitters (the paper's Simple Genetic Algorithm and a constrained least-squares
  fit that cannot park a pole next to the data).
* ``ConstantD2`` -- the conventional fixed pivot.
* ``TwoRowD2`` -- a two-row (radiocarpal + midcarpal) wrist after Gonzalez et al. /
  OpenSim, whose effective d2 is whatever the paper's inverse kinematics returns on
  its fingertip poses.

``d2_model_by_name`` resolves the registry names in ``D2_MODEL_NAMES`` or a fit JSON
written by ``python -m misalign.fit``. ``goodness_of_fit`` and
``validate_per_subject`` reproduce the paper's statistics.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol, runtime_checkable

import numpy as np

from misalign import wrist

__all__ = [
    "D2Model", "D2PoleError", "D2FitError", "RationalD2", "ConstantD2", "TwoRowD2",
    "FitResult", "default_d2_model", "d2_model_by_name", "d2_model_from_dict",
    "D2_MODEL_NAMES", "goodness_of_fit", "validate_per_subject",
    "PUBLISHED_COEFFICIENTS", "PUBLISHED_NEUTRAL_D2_MM",
]

# Eq. (fit_d) exactly as printed, in the order a1..a11 of eq. (fit_z).
PUBLISHED_COEFFICIENTS = (18.00, -10.60, -290.93, -2.23, -29.46, 94.62, 2563.09,
                          2.12, 37.01, -25.75, -606.53)
PUBLISHED_NEUTRAL_D2_MM = 18.00

# The paper's reported statistics, printed beside ours for reference.
PAPER_GOODNESS_OF_FIT = {"sse": 7565.68, "rmse": 1.35, "r": 0.96, "r2": 0.93}
PAPER_VALIDATION = {"deviation_mean_mm": -0.39, "deviation_sd_mm": 3.14,
                    "percentage_error_mean": 8.00, "percentage_error_sd": 3.27}


@runtime_checkable
class D2Model(Protocol):
    """Anything that maps wrist angles (rad) to d2 (mm) and serialises itself."""

    name: str

    def __call__(self, rud_rad, fe_rad) -> np.ndarray: ...

    def to_dict(self) -> dict: ...


class D2PoleError(ValueError):
    """A rational d2 model evaluated where its denominator vanishes, changes sign or
    comes closer to zero than the model's ``min_denominator``.

    ``index`` is the flat index (into the broadcast rud/fe shape) of the first
    offending sample; ``rud_deg``, ``fe_deg`` and ``denominator`` describe it.
    """

    def __init__(self, message, index=None, rud_deg=None, fe_deg=None, denominator=None):
        super().__init__(message)
        self.index = index
        self.rud_deg = rud_deg
        self.fe_deg = fe_deg
        self.denominator = denominator


class D2FitError(D2PoleError):
    """No pole-free rational fit exists for the data (or the data cannot be fitted)."""


def _broadcast_angles(rud_rad, fe_rad):
    rud = np.asarray(rud_rad, dtype=float)
    fe = np.asarray(fe_rad, dtype=float)
    if rud.shape != fe.shape:
        rud, fe = np.broadcast_arrays(rud, fe)
    return rud, fe


def _raise_if_not_finite(rud, fe, what="d2 model"):
    """ValueError naming the first non-finite sample; a no-op when all are finite."""
    bad = ~(np.isfinite(rud) & np.isfinite(fe))
    if bad.any():
        index = int(np.flatnonzero(bad.ravel())[0])
        raise ValueError(
            f"{what}: non-finite wrist angle at sample {index}: "
            f"rud={rud.ravel()[index]!r} rad, fe={fe.ravel()[index]!r} rad")


# --------------------------------------------------------------------------- rational


class RationalD2:
    """Eq. (fit_z): d2 as a ratio of two quadratics in the wrist angles (radians).

        d2 = (a1 + a3 x + a5 y + a7 x^2 + a9 y^2 + a11 x y)
             / (1 + a2 x + a4 y + a6 x^2 + a8 y^2 + a10 x y),
        x = beta3 (RUD, ulnar positive), y = fe_sign * beta4 (beta4 flexion positive).

    The paper's text says "unknown parameters a_j (j = 1, ..., 10)" but the formula
    has eleven (a1..a11, numerator odd, denominator even); all eleven are kept.

    ``fe_sign`` = +1 reads y as flexion-positive (Table I's convention); -1 reads it
    extension-positive, which is the reading of eq. (fit_d) that agrees with the
    paper's text (see ``published_extension_positive``).

    Pole guard: the denominator is 1 at neutral, so ``min_denominator`` (default 0.05)
    is a fraction of its neutral value. Evaluating where the denominator is below it
    -- which includes where it vanishes or has changed sign from neutral -- raises
    ``D2PoleError`` naming the first offending sample. Pass ``allow_pole=True`` (or
    call ``evaluate_unguarded``) to evaluate anyway. NaN/inf angles raise ValueError.
    """

    def __init__(self, coefficients, fe_sign=+1, name="rational", min_denominator=0.05,
                 fit_info=None):
        coefficients = np.asarray(coefficients, dtype=float).reshape(-1)
        if coefficients.shape != (11,):
            raise ValueError(f"RationalD2 needs 11 coefficients a1..a11, got {coefficients.size}")
        if not np.all(np.isfinite(coefficients)):
            raise ValueError("RationalD2 coefficients must be finite")
        if fe_sign not in (1, -1):
            raise ValueError(f"fe_sign must be +1 or -1, got {fe_sign!r}")
        if not (min_denominator >= 0.0):
            raise ValueError(f"min_denominator must be >= 0, got {min_denominator!r}")
        self.coefficients = coefficients
        self.coefficients.setflags(write=False)
        self.fe_sign = int(fe_sign)
        self.name = str(name)
        self.min_denominator = float(min_denominator)
        self.fit_info = fit_info
        a = coefficients
        # Numerator and denominator in monomial order (1, x, y, x^2, y^2, xy).
        self._numerator = (a[0], a[2], a[4], a[6], a[8], a[10])
        self._denominator = (1.0, a[1], a[3], a[5], a[7], a[9])

    # Paper models ---------------------------------------------------------------

    @classmethod
    def published(cls, min_denominator=0.05):
        """Eq. (fit_d) exactly as printed, beta4 flexion-positive as in Table I.

        18.00 mm at neutral, but its denominator vanishes inside the protocol's range
        (beta3 ~ 1-14 deg ulnar, beta4 ~ 11-30 deg flexion): -45.4 mm at (10, 20) deg.
        At beta3 = 0 it rises with flexion (16.7 mm at 10 deg extension, 30.8 mm at 30
        deg flexion), contradicting the paper's text (d2 larger in extension,
        Spearman -0.97 against beta4). Kept to show the problem.
        """
        return cls(PUBLISHED_COEFFICIENTS, fe_sign=+1, name="published-as-printed",
                   min_denominator=min_denominator)

    @classmethod
    def published_extension_positive(cls, min_denominator=0.05):
        """Eq. (fit_d)'s coefficients with beta4 read extension-positive (fe_sign=-1).

        This is the reading that agrees with the paper's text: d2 falls with flexion
        (20.71 mm at 10 deg extension -> 15.85 mm at 30 deg flexion, beta3 = 0) and
        the denominator has no zero on the protocol box. It comes close, though: the
        denominator's minimum over [-20, 30] x [-10, 30] deg is ~0.073 at 10 deg
        extension and beta3 ~ 4.6 deg ulnar, which is why the default guard threshold
        is 0.05. The library's default d2 model (``default_d2_model``).
        """
        return cls(PUBLISHED_COEFFICIENTS, fe_sign=-1, name="published-extension-positive",
                   min_denominator=min_denominator)

    # Evaluation -----------------------------------------------------------------

    @staticmethod
    def _poly(c, x, y, xx, yy, xy, out=None):
        # In-place accumulation: one temporary, no per-term allocations.
        out = np.multiply(x, c[1], out=out)
        out += c[0]
        tmp = np.multiply(y, c[2])
        out += tmp
        np.multiply(xx, c[3], out=tmp)
        out += tmp
        np.multiply(yy, c[4], out=tmp)
        out += tmp
        np.multiply(xy, c[5], out=tmp)
        out += tmp
        return out

    def _parts(self, rud, fe):
        with np.errstate(invalid="ignore", over="ignore"):  # non-finite input: reported later
            return self._parts_unchecked(rud, fe)

    def _parts_unchecked(self, rud, fe):
        if rud.ndim == 0:
            # numpy returns scalars (no out= buffers) for 0-d arrays: work in 1-d.
            numerator, denominator = self._parts_unchecked(rud.reshape(1), fe.reshape(1))
            return numerator.reshape(()), denominator.reshape(())
        x = rud
        y = fe if self.fe_sign == 1 else np.negative(fe)
        xx = np.multiply(x, x)
        yy = np.multiply(y, y)
        xy = np.multiply(x, y)
        numerator = self._poly(self._numerator, x, y, xx, yy, xy)
        denominator = self._poly(self._denominator, x, y, xx, yy, xy)
        return numerator, denominator

    def denominator(self, rud_rad, fe_rad):
        """The denominator of eq. (fit_z) (1 at neutral), broadcast over the angles."""
        rud, fe = _broadcast_angles(rud_rad, fe_rad)
        return self._parts(rud, fe)[1]

    def check_domain(self, rud_rad, fe_rad):
        """Raise D2PoleError (or ValueError for NaN/inf) unless every sample is safe."""
        rud, fe = _broadcast_angles(rud_rad, fe_rad)
        _raise_if_not_finite(rud, fe, self.name)
        self._check_denominator(rud, fe, self._parts(rud, fe)[1])

    def _check_denominator(self, rud, fe, denominator):
        ok = denominator >= self.min_denominator
        if self.min_denominator == 0.0:
            ok &= denominator > 0.0
        if np.all(ok):
            return
        index = int(np.flatnonzero(~ok.ravel())[0])
        value = float(denominator.ravel()[index])
        rud_deg = math.degrees(float(np.broadcast_to(rud, denominator.shape).ravel()[index]))
        fe_deg = math.degrees(float(np.broadcast_to(fe, denominator.shape).ravel()[index]))
        if value == 0.0:
            why = "vanishes"
        elif value < 0.0:
            why = "has changed sign from +1 at neutral"
        else:
            why = f"is below min_denominator={self.min_denominator:g} (fraction of neutral)"
        raise D2PoleError(
            f"{self.name}: pole of the rational d2 model at sample {index} "
            f"(rud={rud_deg:.3f} deg, fe={fe_deg:.3f} deg): denominator {value:.6g} {why}; "
            f"pass allow_pole=True to evaluate anyway",
            index=index, rud_deg=rud_deg, fe_deg=fe_deg, denominator=value)

    def __call__(self, rud_rad, fe_rad, *, allow_pole=False):
        rud, fe = _broadcast_angles(rud_rad, fe_rad)
        numerator, denominator = self._parts(rud, fe)
        if allow_pole:
            if not (np.all(np.isfinite(rud)) and np.all(np.isfinite(fe))):
                _raise_if_not_finite(rud, fe, self.name)
        else:
            # NaN fails the comparison, so one pass catches NaN angles and poles;
            # inf angles show up as a non-finite numerator sum.
            safe = (np.all(denominator > 0.0) if self.min_denominator == 0.0
                    else np.all(denominator >= self.min_denominator))
            if not (safe and np.isfinite(np.add.reduce(numerator, axis=None))):
                _raise_if_not_finite(rud, fe, self.name)
                self._check_denominator(rud, fe, denominator)
        with np.errstate(divide="ignore", invalid="ignore"):
            numerator /= denominator
        return numerator

    def evaluate_unguarded(self, rud_rad, fe_rad):
        """Evaluate eq. (fit_z) even at or across a pole (explicit opt-in)."""
        return self(rud_rad, fe_rad, allow_pole=True)

    # Serialisation ----------------------------------------------------------------

    def to_dict(self):
        d = {"type": "rational", "name": self.name,
             "coefficients": [float(c) for c in self.coefficients],
             "fe_sign": self.fe_sign, "min_denominator": self.min_denominator}
        return d

    def __repr__(self):
        return (f"RationalD2(name={self.name!r}, fe_sign={self.fe_sign:+d}, "
                f"coefficients={[round(float(c), 6) for c in self.coefficients]})")

    # Fitting ----------------------------------------------------------------------

    @classmethod
    def fit(cls, rud_rad, fe_rad, d2_mm, method="lsq", weights=None, seed=0, fe_sign=+1,
            *, generations=2000, denominator_margin=0.25, domain_padding_deg=3.0,
            name=None, min_denominator=0.05):
        """Fit eq. (fit_z) to samples (rud_rad, fe_rad, d2_mm); returns a ``FitResult``.

        The fitted model is ``result.model`` (a RationalD2 whose ``fit_info`` is the
        result). ``weights`` are eq. (fit_sse)'s w_i (default 1).

        method="lsq" (default): constrained least squares that keeps the denominator
            >= ``denominator_margin`` (fraction of its neutral value) on every data
            point AND on a grid over the data's bounding box padded by
            ``domain_padding_deg``. Starts: the quadratic polynomial fit (denominator
            1), the iterated linearised fit (Sanathanan-Koerner) and its constrained
            version; each is polished on the true residuals (scipy least_squares (Levenberg-Marquardt)
            when the constraint is inactive, SLSQP with the linear-in-denominator
            inequality constraints when it is active); the lowest feasible SSE wins.
            Deterministic; ``seed`` is recorded but not used.
        method="sga": the paper's Simple Genetic Algorithm (see ``_fit_sga``), run for
            ``generations`` generations from numpy Generator(seed).

        Candidates with a pole (denominator below the margin) on the data domain are
        infeasible for both methods. Raises D2FitError if the data cannot be fitted.
        """
        result = _fit_rational(
            rud_rad, fe_rad, d2_mm, method=method, weights=weights, seed=seed,
            fe_sign=fe_sign, generations=generations,
            denominator_margin=denominator_margin, domain_padding_deg=domain_padding_deg)
        model = cls(result["coefficients"], fe_sign=fe_sign,
                    name=name or f"fitted-{method}", min_denominator=min_denominator)
        fit_result = FitResult(model=model, sse=result["sse"], method=method,
                               iterations=result["iterations"], converged=result["converged"],
                               seed=seed, n_samples=result["n_samples"],
                               min_denominator_on_domain=result["min_denominator_on_domain"])
        model.fit_info = fit_result
        return fit_result


@dataclass
class FitResult:
    """Outcome of ``RationalD2.fit``. ``iterations`` counts optimiser iterations
    (lsq) or generations (sga); ``min_denominator_on_domain`` is the smallest
    denominator over the data and the padded box the fit was constrained on."""

    model: RationalD2
    sse: float
    method: str
    iterations: int
    converged: bool
    seed: int
    n_samples: int
    min_denominator_on_domain: float = float("nan")

    def to_dict(self):
        return {"sse": float(self.sse), "method": self.method, "iterations": int(self.iterations),
                "converged": bool(self.converged), "seed": int(self.seed),
                "n_samples": int(self.n_samples),
                "min_denominator_on_domain": float(self.min_denominator_on_domain)}


# --------------------------------------------------------------------------- fitting
# Both fitters work in scaled coordinates u = x / sx, v = y / sy (sx, sy = the data's
# largest |angle|) so the eleven unknowns have comparable sizes; the coefficients
# are mapped back to radians at the end. The parameter vector theta holds the six
# numerator coefficients (1, u, v, u^2, v^2, uv) then the five non-constant
# denominator ones.

_MONOMIAL_POWERS = ((0, 0), (1, 0), (0, 1), (2, 0), (0, 2), (1, 1))
# Numerator a1,a3,a5,a7,a9,a11 and denominator a2,a4,a6,a8,a10, zero-based.
_NUMERATOR_INDEX = (0, 2, 4, 6, 8, 10)
_DENOMINATOR_INDEX = (1, 3, 5, 7, 9)


def _monomials(u, v):
    return np.stack([np.ones_like(u), u, v, u * u, v * v, u * v], axis=-1)


def _theta_to_coefficients(theta, sx, sy):
    factors = np.array([1.0 / (sx ** i * sy ** j) for i, j in _MONOMIAL_POWERS])
    coefficients = np.empty(11)
    coefficients[list(_NUMERATOR_INDEX)] = theta[:6] * factors
    coefficients[list(_DENOMINATOR_INDEX)] = theta[6:] * factors[1:]
    return coefficients


class _FitProblem:
    """Data, weights and the denominator-constraint points of one rational fit."""

    def __init__(self, rud_rad, fe_rad, d2_mm, weights, fe_sign, denominator_margin,
                 domain_padding_deg, grid_points=31):
        rud = np.asarray(rud_rad, dtype=float).ravel()
        fe = np.asarray(fe_rad, dtype=float).ravel()
        z = np.asarray(d2_mm, dtype=float).ravel()
        if not (rud.size == fe.size == z.size):
            raise D2FitError(f"rud, fe and d2 differ in length: {rud.size}, {fe.size}, {z.size}")
        if rud.size < 30:
            raise D2FitError(f"fitting 11 coefficients needs at least 30 samples, got {rud.size}")
        for label, values in (("rud", rud), ("fe", fe), ("d2", z)):
            bad = np.flatnonzero(~np.isfinite(values))
            if bad.size:
                raise D2FitError(f"non-finite {label} at sample {bad[0]}: {values[bad[0]]!r}")
        w = np.ones_like(z) if weights is None else np.broadcast_to(
            np.asarray(weights, dtype=float), z.shape).copy()
        if np.any(~np.isfinite(w)) or np.any(w < 0) or not np.any(w > 0):
            raise D2FitError("weights must be finite, non-negative and not all zero")
        x, y = rud, fe_sign * fe
        self.sx = max(float(np.max(np.abs(x))), 1e-3)
        self.sy = max(float(np.max(np.abs(y))), 1e-3)
        self.z, self.w, self.sqrt_w = z, w, np.sqrt(w)
        self.basis = _monomials(x / self.sx, y / self.sy)
        pad = math.radians(domain_padding_deg)
        gx = np.linspace(x.min() - pad, x.max() + pad, grid_points) / self.sx
        gy = np.linspace(y.min() - pad, y.max() + pad, grid_points) / self.sy
        GU, GV = np.meshgrid(gx, gy)
        self.grid_basis = _monomials(GU.ravel(), GV.ravel())
        # A finer grid to verify (and, if violated, extend) the constraint set: a
        # quadratic denominator with large coefficients can dip between coarse nodes.
        fx = np.linspace(gx[0], gx[-1], 5 * grid_points)
        fy = np.linspace(gy[0], gy[-1], 5 * grid_points)
        FU, FV = np.meshgrid(fx, fy)
        self.check_basis = np.vstack([_monomials(FU.ravel(), FV.ravel()), self.basis])
        self.margin = float(denominator_margin)
        self.n = z.size
        self.total_weight = float(np.sum(w))
        # The constraint rows start as grid + a deterministic subsample of the data;
        # data rows that end up violated are added and the fit redone (active set).
        stride = max(1, self.n // 400)
        self.constraint_basis = np.vstack([self.grid_basis, self.basis[::stride]])

    def denominator(self, theta, basis=None):
        basis = self.basis if basis is None else basis
        return 1.0 + basis[:, 1:] @ theta[6:]

    def residuals(self, theta):
        return self.sqrt_w * (self.z - (self.basis @ theta[:6]) / self.denominator(theta))

    def jacobian(self, theta):
        den = self.denominator(theta)
        fitted = (self.basis @ theta[:6]) / den
        J = np.empty((self.n, 11))
        J[:, :6] = -(self.sqrt_w / den)[:, None] * self.basis
        J[:, 6:] = (self.sqrt_w * fitted / den)[:, None] * self.basis[:, 1:]
        return J

    def sse(self, theta):
        if self.min_denominator(theta) < self.margin * (1 - 1e-9):
            return math.inf
        return float(np.sum(self.residuals(theta) ** 2))

    def min_denominator(self, theta):
        return float(np.min(self.denominator(theta, self.check_basis)))

    def polynomial_start(self):
        # Denominator 1: a weighted quadratic polynomial fit, always pole-free.
        A = self.sqrt_w[:, None] * self.basis
        p, *_ = np.linalg.lstsq(A, self.sqrt_w * self.z, rcond=None)
        return np.concatenate([p, np.zeros(5)])

    def sanathanan_koerner_start(self, iterations=30):
        """Iterated linearised fit: min sum w (N - z D)^2 / D_prev^2 (Levi, then SK)."""
        theta = self.polynomial_start()
        A_n = self.basis
        A_d = -self.z[:, None] * self.basis[:, 1:]
        for _ in range(iterations):
            den = self.denominator(theta)
            if np.any(np.abs(den) < 1e-6):
                break
            scale = self.sqrt_w / np.abs(den)
            A = scale[:, None] * np.hstack([A_n, A_d])
            new, *_ = np.linalg.lstsq(A, scale * self.z, rcond=None)
            if not np.all(np.isfinite(new)):
                break
            change = np.max(np.abs(new - theta))
            theta = new
            if change < 1e-10:
                break
        return theta


def _polish_least_squares(problem, theta0):
    from scipy.optimize import least_squares

    result = least_squares(problem.residuals, theta0, jac=problem.jacobian, method="lm",
                           x_scale="jac", xtol=1e-12, ftol=1e-12, gtol=1e-12, max_nfev=1000)
    return result.x, int(result.nfev), bool(result.success)


def _polish_constrained(problem, theta0):
    """SLSQP on the true SSE with the linear constraints 1 + B q >= margin."""
    from scipy.optimize import minimize

    scale = 1.0 / problem.total_weight
    iterations, converged, theta = 0, False, theta0
    for _ in range(6):  # active-set rounds: add data/fine-grid rows that ended up violated
        rows = problem.constraint_basis[:, 1:]
        constraint = {"type": "ineq",
                      "fun": lambda t, rows=rows: 1.0 + rows @ t[6:] - problem.margin,
                      "jac": lambda t, rows=rows: np.hstack([np.zeros((rows.shape[0], 6)), rows])}

        def objective(t):
            r = problem.residuals(t)
            return 0.5 * scale * float(r @ r), scale * (problem.jacobian(t).T @ r)

        result = minimize(objective, theta, jac=True, method="SLSQP", constraints=[constraint],
                          options={"maxiter": 500, "ftol": 1e-12})
        iterations += int(result.nit)
        # Status 8 (positive directional derivative in the line search) means SLSQP
        # stopped at the precision limit of the objective: converged for our purpose.
        converged = bool(result.success or result.status == 8)
        theta = result.x
        violated = np.flatnonzero(problem.denominator(theta, problem.check_basis)
                                  < problem.margin * (1 - 1e-9))
        if violated.size == 0:
            break
        problem.constraint_basis = np.vstack([problem.constraint_basis,
                                              problem.check_basis[violated]])
    return theta, iterations, converged


def _fit_lsq(problem):
    candidates = []
    starts = [problem.polynomial_start(), problem.sanathanan_koerner_start()]
    for start in starts:
        if not np.all(np.isfinite(start)):
            continue
        theta, iterations, converged = _polish_least_squares(problem, start)
        candidates.append((problem.sse(theta), iterations, converged, theta))
    best_unconstrained = min(candidates, key=lambda c: c[0])
    if not math.isfinite(best_unconstrained[0]):
        # The unconstrained optimum parks a pole on the domain: constrain it. SLSQP
        # runs from feasible starts only (from an infeasible one it spends most of
        # its time restoring feasibility): the polynomial fit, the SK fit if
        # feasible, and the furthest feasible point on the segment from the
        # polynomial fit towards each unconstrained optimum.
        polynomial = starts[0]
        constrained_starts = [polynomial]
        if math.isfinite(problem.sse(starts[1])):
            constrained_starts.append(starts[1])
        for _, _, _, optimum in candidates:
            for fraction in (0.9, 0.75, 0.5, 0.25):
                blend = polynomial + fraction * (optimum - polynomial)
                if math.isfinite(problem.sse(blend)):
                    constrained_starts.append(blend)
                    break
        for start in constrained_starts:
            theta, iterations, converged = _polish_constrained(problem, start)
            candidates.append((problem.sse(theta), iterations, converged, theta))
    sse, iterations, converged, theta = min(candidates, key=lambda c: c[0])
    if not math.isfinite(sse):
        raise D2FitError("no rational d2 fit keeps the denominator above "
                         f"{problem.margin:g} on the data and the padded box")
    return theta, sse, iterations, converged


def _fit_sga(problem, seed, generations, population_size=20, crossover_probability=0.85,
             mutation_rate=0.005):
    """The paper's Simple Genetic Algorithm, real-coded.

    Chromosome: the 11 coefficients (scaled coordinates). Genes start uniform in a
    box centred on the quadratic polynomial fit (numerator half-width 2 max(|p|,
    SD(d2)), denominator +-1). Each generation: parents mate in random pairs (random
    mating selection, no fitness bias); uniform crossover with probability 0.85
    (each gene swapped with probability 1/2); mutation resets a gene uniformly in
    its box with probability 0.005. Survivors are the best ``population_size`` of
    parents + offspring (elitist truncation -- our addition; the paper does not say
    how survivors are chosen). Fitness = SSE; a pole on the domain gives SSE = inf.
    Reproducible from numpy Generator(seed).
    """
    rng = np.random.Generator(np.random.PCG64(seed))
    centre = problem.polynomial_start()
    spread = max(float(np.std(problem.z)), 1e-6)
    half_width = np.concatenate([2.0 * np.maximum(np.abs(centre[:6]), spread), np.ones(5)])
    low, high = centre - half_width, centre + half_width

    def fitness(population):
        den = 1.0 + problem.basis[:, 1:] @ population[:, 6:].T
        grid_den = 1.0 + problem.grid_basis[:, 1:] @ population[:, 6:].T
        feasible = (den.min(axis=0) >= problem.margin) & (grid_den.min(axis=0) >= problem.margin)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            fitted = (problem.basis @ population[:, :6].T) / den
            sse = np.sum(problem.w[:, None] * (problem.z[:, None] - fitted) ** 2, axis=0)
        sse[~feasible | ~np.isfinite(sse)] = np.inf
        return sse

    population = rng.uniform(low, high, size=(population_size, 11))
    scores = fitness(population)
    for _ in range(generations):
        mates = rng.permutation(population_size).reshape(-1, 2)
        parents_a, parents_b = population[mates[:, 0]], population[mates[:, 1]]
        cross = rng.random(len(mates)) < crossover_probability
        swap = (rng.random(parents_a.shape) < 0.5) & cross[:, None]
        child_a = np.where(swap, parents_b, parents_a)
        child_b = np.where(swap, parents_a, parents_b)
        children = np.vstack([child_a, child_b])
        mutate = rng.random(children.shape) < mutation_rate
        children = np.where(mutate, rng.uniform(low, high, size=children.shape), children)
        pool = np.vstack([population, children])
        pool_scores = np.concatenate([scores, fitness(children)])
        keep = np.argsort(pool_scores, kind="stable")[:population_size]
        population, scores = pool[keep], pool_scores[keep]
    best = int(np.argmin(scores))
    if not math.isfinite(scores[best]):
        raise D2FitError(f"SGA found no pole-free fit in {generations} generations "
                         f"(denominator >= {problem.margin:g} on the data and padded box)")
    return population[best], float(scores[best]), generations, True


def _fit_rational(rud_rad, fe_rad, d2_mm, *, method, weights, seed, fe_sign, generations,
                  denominator_margin, domain_padding_deg):
    if method not in ("lsq", "sga"):
        raise ValueError(f"method must be 'lsq' or 'sga', got {method!r}")
    if fe_sign not in (1, -1):
        raise ValueError(f"fe_sign must be +1 or -1, got {fe_sign!r}")
    problem = _FitProblem(rud_rad, fe_rad, d2_mm, weights, fe_sign, denominator_margin,
                          domain_padding_deg)
    if method == "lsq":
        theta, sse, iterations, converged = _fit_lsq(problem)
    else:
        theta, sse, iterations, converged = _fit_sga(problem, seed, int(generations))
    return {"coefficients": _theta_to_coefficients(theta, problem.sx, problem.sy),
            "sse": sse, "iterations": iterations, "converged": converged,
            "n_samples": problem.n, "min_denominator_on_domain": problem.min_denominator(theta)}


# --------------------------------------------------------------------------- constant


class ConstantD2:
    """The conventional wrist: a fixed pivot d2_mm along X0 whatever the angles."""

    def __init__(self, d2_mm=PUBLISHED_NEUTRAL_D2_MM, name="fixed-centre"):
        self.d2_mm = float(d2_mm)
        if not math.isfinite(self.d2_mm):
            raise ValueError(f"ConstantD2 needs a finite d2_mm, got {d2_mm!r}")
        self.name = str(name)

    def __call__(self, rud_rad, fe_rad):
        rud, fe = _broadcast_angles(rud_rad, fe_rad)
        _raise_if_not_finite(rud, fe, self.name)
        return np.full(rud.shape, self.d2_mm)

    def to_dict(self):
        return {"type": "constant", "name": self.name, "d2_mm": self.d2_mm}

    def __repr__(self):
        return f"ConstantD2(d2_mm={self.d2_mm}, name={self.name!r})"


# --------------------------------------------------------------------------- two-row

# {5}'s orientation at neutral in {0}: columns n = X0, o = Z0, a = -Y0 (Table I).
_R_NEUTRAL_05 = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


def _rotation_rud_then_fe(rud_rad, fe_rad):
    """Rz(rud) Ry(-fe): RUD about Z0 (volar), then FE about the RUD-turned axis
    [sin rud, -cos rud, 0] -- the same rotation as the paper's chain (n of
    ``wrist.forward_kinematics`` = this matrix times X0). Shape (..., 3, 3)."""
    c3, s3 = np.cos(rud_rad), np.sin(rud_rad)
    c4, s4 = np.cos(fe_rad), np.sin(fe_rad)
    R = np.empty(np.shape(c3 * c4) + (3, 3))
    R[..., 0, 0] = c3 * c4
    R[..., 0, 1] = -s3
    R[..., 0, 2] = -c3 * s4
    R[..., 1, 0] = s3 * c4
    R[..., 1, 1] = c3
    R[..., 1, 2] = -s3 * s4
    R[..., 2, 0] = s4
    R[..., 2, 1] = 0.0
    R[..., 2, 2] = c4
    return R


class TwoRowD2:
    """A two-row wrist (radiocarpal + midcarpal joints) after Gonzalez et al., as in
    OpenSim's wrist model, seen through the paper's single-centre model.

    Geometry (mm, along X0 at neutral): radiocarpal centre at ``radiocarpal_centre_mm``,
    midcarpal centre ``row_spacing_mm`` further distal, fingertip
    ``fingertip_from_midcarpal_mm`` beyond that. Each row turns RUD-then-FE about the
    paper's axes (Z0 volar for RUD, the RUD-turned [sin b3, -cos b3, 0] for FE); the
    proximal row takes ``split`` of each angle, the distal row the rest:

        X_0F = Trans(c_rc) R(split*b) Trans(spacing X) R((1-split)*b) Trans(L X) R_neutral

    The effective d2 (``__call__``) is what ``wrist.inverse_kinematics`` returns on
    these fingertip poses with a4 = the neutral distance from the effective centre
    (``effective_centre_mm``, default: midway between the rows, i.e. 18 mm = the
    paper's neutral d2 with the defaults) to the fingertip. Computed from geometry,
    never fitted. The angles the IK returns equal (rud, fe) exactly for pure FE or
    pure RUD; in combined motion two half-rotations do not compose to the chain's
    single rotation, so they differ slightly (second order).

    What the geometry gives (equal split, tested in tests/test_d2.py):

    * Planar FE: d2_eff(f) = c_rc + s cos(f/2) + (c_eff - c_rc - s) cos f
      = c_eff + s f^2 / 8 - 7 s f^4 / 384 + ... with c_eff midway: an EVEN function of FE. The
      centre moves the same way in flexion and extension (here distally, by only
      0.66 mm at 30 deg), so a two-row rotation mechanism cannot produce the paper's
      monotonic d2-vs-FE relation (Spearman -0.97); on the protocol (10 deg ext ->
      30 deg flex) its Spearman against beta4 is positive.
    * The instantaneous centre of rotation (``centre_path``) is the midpoint of the
      radiocarpal and the current midcarpal centre: it swings volarly in flexion,
      dorsally in extension, and proximally as the wrist leaves neutral either way.
    * ``off_axis_residual_mm``: p - a4 n leaves the X0 axis by s f^3 / 16 + ... (0.18
      mm at 30 deg) -- the part the improved model cannot represent at all.
    """

    def __init__(self, radiocarpal_centre_mm=8.0, row_spacing_mm=20.0,
                 fingertip_from_midcarpal_mm=170.0, split=0.5, effective_centre_mm=None,
                 name="two-row"):
        self.radiocarpal_centre_mm = float(radiocarpal_centre_mm)
        self.row_spacing_mm = float(row_spacing_mm)
        self.fingertip_from_midcarpal_mm = float(fingertip_from_midcarpal_mm)
        self.split = float(split)
        if not 0.0 <= self.split <= 1.0:
            raise ValueError(f"split must be in [0, 1], got {split!r}")
        if effective_centre_mm is None:
            effective_centre_mm = self.radiocarpal_centre_mm + 0.5 * self.row_spacing_mm
        self.effective_centre_mm = float(effective_centre_mm)
        self.name = str(name)

    @property
    def a4_mm(self):
        """Neutral distance from the effective centre to the fingertip."""
        return (self.radiocarpal_centre_mm + self.row_spacing_mm
                + self.fingertip_from_midcarpal_mm - self.effective_centre_mm)

    def _row_rotations(self, rud, fe):
        R1 = _rotation_rud_then_fe(self.split * rud, self.split * fe)
        R2 = _rotation_rud_then_fe((1.0 - self.split) * rud, (1.0 - self.split) * fe)
        return R1, R2

    def forward_kinematics(self, rud_rad, fe_rad):
        """Fingertip pose X_0F (..., 4, 4) in {0}, with {5}'s axis convention."""
        rud, fe = _broadcast_angles(rud_rad, fe_rad)
        _raise_if_not_finite(rud, fe, self.name)
        R1, R2 = self._row_rotations(rud, fe)
        R = R1 @ R2
        p = np.zeros(rud.shape + (3,))
        p[..., 0] = self.radiocarpal_centre_mm
        p += self.row_spacing_mm * R1[..., :, 0] + self.fingertip_from_midcarpal_mm * R[..., :, 0]
        X = np.zeros(rud.shape + (4, 4))
        X[..., :3, :3] = R @ _R_NEUTRAL_05
        X[..., :3, 3] = p
        X[..., 3, 3] = 1.0
        return X

    def midcarpal_centre(self, rud_rad, fe_rad):
        """Current midcarpal centre in {0} (..., 3)."""
        rud, fe = _broadcast_angles(rud_rad, fe_rad)
        R1, _ = self._row_rotations(rud, fe)
        c = self.row_spacing_mm * R1[..., :, 0]
        c[..., 0] += self.radiocarpal_centre_mm
        return c

    def __call__(self, rud_rad, fe_rad):
        d2_mm, _, _ = wrist.inverse_kinematics(self.forward_kinematics(rud_rad, fe_rad),
                                               self.a4_mm)
        return d2_mm

    def inverse_kinematics_angles(self, rud_rad, fe_rad):
        """(rud_rad, fe_rad) the paper's IK reports on this wrist's fingertip poses."""
        _, rud, fe = wrist.inverse_kinematics(self.forward_kinematics(rud_rad, fe_rad),
                                              self.a4_mm)
        return rud, fe

    def off_axis_residual_mm(self, rud_rad, fe_rad):
        """|component of p - a4 n off the X0 axis| (mm): what a centre that slides
        along X0 cannot represent. n is the pose's own hand axis."""
        X = self.forward_kinematics(rud_rad, fe_rad)
        centre = X[..., :3, 3] - self.a4_mm * X[..., :3, 0]
        return np.hypot(centre[..., 1], centre[..., 2])

    def centre_path(self, rud_rad, fe_rad, motion="fe"):
        """Instantaneous centre of rotation of the hand relative to the forearm, (..., 3)
        in {0}, mm: the point of the hand's instantaneous screw axis closest to {0}'s
        origin when the wrist moves in ``motion`` ("fe" or "rud"), both rows turning
        at their split rates. For planar FE with equal split it is the midpoint of the
        radiocarpal and the current midcarpal centre."""
        rud, fe = _broadcast_angles(rud_rad, fe_rad)
        _raise_if_not_finite(rud, fe, self.name)
        R1, _ = self._row_rotations(rud, fe)
        c1 = np.zeros(rud.shape + (3,))
        c1[..., 0] = self.radiocarpal_centre_mm
        c2 = c1 + self.row_spacing_mm * R1[..., :, 0]
        if motion == "fe":
            # FE axis of each row: the row's own RUD-turned -Y, expressed in {0}.
            axis1 = _rotation_rud_then_fe(self.split * rud, np.zeros_like(rud))[..., :, 1] * -1.0
            axis2_local = _rotation_rud_then_fe((1 - self.split) * rud, np.zeros_like(rud))[..., :, 1] * -1.0
            axis2 = np.einsum("...ij,...j->...i", R1, axis2_local)
        elif motion == "rud":
            axis1 = np.broadcast_to([0.0, 0.0, 1.0], rud.shape + (3,))
            # The distal row's RUD axis is its own Z, turned by the proximal row.
            axis2 = R1[..., :, 2]
        else:
            raise ValueError(f"motion must be 'fe' or 'rud', got {motion!r}")
        omega1 = self.split * axis1
        omega2 = (1.0 - self.split) * axis2
        omega = omega1 + omega2
        # Velocity of the body point at {0}'s origin: sum of -omega_k x c_k.
        v_origin = -np.cross(omega1, c1) - np.cross(omega2, c2)
        return np.cross(omega, v_origin) / np.sum(omega * omega, axis=-1)[..., None]

    def to_dict(self):
        return {"type": "two-row", "name": self.name,
                "radiocarpal_centre_mm": self.radiocarpal_centre_mm,
                "row_spacing_mm": self.row_spacing_mm,
                "fingertip_from_midcarpal_mm": self.fingertip_from_midcarpal_mm,
                "split": self.split, "effective_centre_mm": self.effective_centre_mm}

    def __repr__(self):
        return f"TwoRowD2({self.to_dict()})"


# --------------------------------------------------------------------------- registry

D2_MODEL_NAMES = ("published-extension-positive", "published-as-printed", "fixed-centre",
                  "two-row")


def default_d2_model():
    """The library's default: eq. (fit_d) read extension-positive (agrees with the text)."""
    return RationalD2.published_extension_positive()


def d2_model_from_dict(data):
    """Rebuild a model from ``model.to_dict()`` (or from a misalign.fit JSON)."""
    if not isinstance(data, dict):
        raise ValueError(f"d2 model description must be a JSON object, got {type(data).__name__}")
    if "model" in data and isinstance(data["model"], dict):
        data = data["model"]
    kind = data.get("type")
    try:
        if kind == "rational":
            return RationalD2(data["coefficients"], fe_sign=int(data.get("fe_sign", 1)),
                              name=data.get("name", "rational"),
                              min_denominator=float(data.get("min_denominator", 0.05)))
        if kind == "constant":
            return ConstantD2(data["d2_mm"], name=data.get("name", "fixed-centre"))
        if kind == "two-row":
            kwargs = {k: data[k] for k in ("radiocarpal_centre_mm", "row_spacing_mm",
                                           "fingertip_from_midcarpal_mm", "split",
                                           "effective_centre_mm") if k in data}
            return TwoRowD2(name=data.get("name", "two-row"), **kwargs)
    except (KeyError, TypeError) as error:
        raise ValueError(f"d2 model description of type {kind!r} is incomplete: {error}") from None
    raise ValueError(f"unknown d2 model type {kind!r}")


def d2_model_by_name(name_or_path):
    """A registry name from ``D2_MODEL_NAMES`` or the path of a fit JSON."""
    if isinstance(name_or_path, str) and name_or_path in D2_MODEL_NAMES:
        return {
            "published-extension-positive": RationalD2.published_extension_positive,
            "published-as-printed": RationalD2.published,
            "fixed-centre": lambda: ConstantD2(PUBLISHED_NEUTRAL_D2_MM, name="fixed-centre"),
            "two-row": TwoRowD2,
        }[name_or_path]()
    path = Path(name_or_path)
    if not path.is_file():
        raise ValueError(f"unknown d2 model {str(name_or_path)!r}: not one of "
                         f"{', '.join(D2_MODEL_NAMES)} and not a readable file")
    try:
        data = json.loads(path.read_text())
        return d2_model_from_dict(data)
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, ValueError) as error:
        message = str(error).splitlines()[0] if str(error) else type(error).__name__
        raise ValueError(f"d2 model file {str(path)!r} is not a d2 model: {message}") from None


# --------------------------------------------------------------------------- statistics


def goodness_of_fit(observed_mm, estimated_mm, weights=None, lowess_frac=2.0 / 3.0):
    """The paper's measures of fit, eqs. (fit_sse), (fit_sr), (fit_rmse), (fit_r_square).

    Returns a dict: ``sse`` = sum w (z - zhat)^2; ``rmse`` = sqrt(SSE / N); ``r`` =
    Pearson correlation of observed vs estimated; ``r2`` = 1 - SSE/SST with SST =
    sum w (z - mean_w z)^2; ``standardized_residuals`` r_i = eps_i / SD(eps) with
    eps_i = sqrt(w_i)(z_i - zhat_i) and SD with N-1; ``lowess`` = (N, 2) array of
    statsmodels' LOWESS of the standardized residuals against the estimates (sorted by
    estimate); ``spearman_rho``/``spearman_p`` of observed vs estimated; ``n``.

    The paper also calls R^2 "the square of the correlation"; R^2 = 1 - SSE/SST equals
    R squared only for a least-squares fit that is linear in its parameters (with an
    intercept); for a rational fit they differ, so both are reported.
    """
    from scipy import stats
    from statsmodels.nonparametric.smoothers_lowess import lowess

    observed = np.asarray(observed_mm, dtype=float).ravel()
    estimated = np.asarray(estimated_mm, dtype=float).ravel()
    if observed.shape != estimated.shape:
        raise ValueError(f"observed and estimated differ in size: {observed.size} vs {estimated.size}")
    n = observed.size
    if n < 3:
        raise ValueError(f"goodness_of_fit needs at least 3 samples, got {n}")
    if not (np.all(np.isfinite(observed)) and np.all(np.isfinite(estimated))):
        raise ValueError("goodness_of_fit: observed and estimated must be finite")
    w = np.ones(n) if weights is None else np.broadcast_to(np.asarray(weights, float), (n,))
    if np.any(w < 0) or not np.all(np.isfinite(w)):
        raise ValueError("goodness_of_fit: weights must be finite and non-negative")
    residual = observed - estimated
    sse = float(np.sum(w * residual ** 2))
    weighted_mean = float(np.sum(w * observed) / np.sum(w))
    sst = float(np.sum(w * (observed - weighted_mean) ** 2))
    epsilon = np.sqrt(w) * residual
    sd_epsilon = float(np.std(epsilon, ddof=1))
    standardized = epsilon / sd_epsilon if sd_epsilon > 0 else np.zeros(n)
    with np.errstate(invalid="ignore", divide="ignore"):
        r = float(np.corrcoef(observed, estimated)[0, 1]) if np.std(estimated) > 0 else float("nan")
    spearman = stats.spearmanr(observed, estimated)
    # delta: LOWESS fits exactly only at points >= 1% of the range apart and
    # interpolates between (statsmodels' advice for large N; O(N^2) otherwise).
    smoothed = lowess(standardized, estimated, frac=lowess_frac, return_sorted=True,
                      delta=0.01 * float(np.ptp(estimated)))
    return {
        "n": int(n), "sse": sse, "rmse": math.sqrt(sse / n), "r": r,
        "r2": 1.0 - sse / sst if sst > 0 else float("nan"),
        "standardized_residuals": standardized, "lowess": np.asarray(smoothed),
        "spearman_rho": float(spearman.statistic), "spearman_p": float(spearman.pvalue),
    }


def validate_per_subject(model, subjects):
    """The paper's validation (Fig. 8): per-subject deviation and percentage error.

    ``subjects`` maps subject id -> (rud_rad, fe_rad, observed_d2_mm) (a dict, or an
    iterable of (subject_id, rud, fe, d2) tuples). For each subject: mean and SD of
    the deviation (estimated - observed, mm) and of the percentage error
    |est - obs| / |obs| * 100; then the across-subject mean and SD of those per-subject
    means (the paper: -0.39 +- 3.14 mm and 8.00 +- 3.27 %), and the same statistics
    pooled over all samples (``pooled_*``): the paper does not say which SD it
    reports, and its +-3.14 mm beside residuals spanning -12..10 mm reads more like
    the pooled one. SDs use ddof=1.
    """
    items = subjects.items() if isinstance(subjects, dict) else (
        (s[0], tuple(s[1:])) for s in subjects)
    per_subject, pooled_deviation, pooled_percentage = {}, [], []
    for subject_id, (rud, fe, observed) in items:
        observed = np.asarray(observed, dtype=float).ravel()
        estimated = np.asarray(model(rud, fe), dtype=float).ravel()
        deviation = estimated - observed
        with np.errstate(divide="ignore"):
            percentage = np.abs(deviation) / np.abs(observed) * 100.0
        pooled_deviation.append(deviation)
        pooled_percentage.append(percentage)
        per_subject[str(subject_id)] = {
            "n": int(observed.size),
            "deviation_mean_mm": float(np.mean(deviation)),
            "deviation_sd_mm": float(np.std(deviation, ddof=1)) if observed.size > 1 else 0.0,
            "percentage_error_mean": float(np.mean(percentage)),
            "percentage_error_sd": float(np.std(percentage, ddof=1)) if observed.size > 1 else 0.0,
        }
    if not per_subject:
        raise ValueError("validate_per_subject needs at least one subject")
    pooled_deviation = np.concatenate(pooled_deviation)
    pooled_percentage = np.concatenate(pooled_percentage)
    means = np.array([s["deviation_mean_mm"] for s in per_subject.values()])
    percentages = np.array([s["percentage_error_mean"] for s in per_subject.values()])
    sd = (lambda v: float(np.std(v, ddof=1)) if v.size > 1 else 0.0)
    return {
        "per_subject": per_subject,
        "deviation_mean_mm": float(np.mean(means)), "deviation_sd_mm": sd(means),
        "percentage_error_mean": float(np.mean(percentages)), "percentage_error_sd": sd(percentages),
        "pooled_deviation_mean_mm": float(np.mean(pooled_deviation)),
        "pooled_deviation_sd_mm": sd(pooled_deviation),
        "pooled_percentage_error_mean": float(np.mean(pooled_percentage)),
        "pooled_percentage_error_sd": sd(pooled_percentage),
        "subjects": len(per_subject),
    }
