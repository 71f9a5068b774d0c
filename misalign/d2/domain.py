"""Where a d2 model may be trusted: its domain of validity (a region of wrist angles and
how it is built for a model) and the plausible range of d2. The evaluation that
clamps, refuses or marks samples outside the domain is ``misalign.d2.evaluation``;
the model's sensitivity to the wrist angles is ``misalign.d2.sensitivities``.

Why (project issue 8): eq. (fit_d) read extension-positive has a valley at 10 deg
extension where its numerator changes sign over a small (but > 5 %) denominator:
20.7 mm at RUD 0, 12.4 mm at 2 deg ulnar, -14.8 mm at 4 deg, -18.4 mm at 4.6 deg. The
pole guard cannot see it; a constant 4 deg ulnar offset on the shipped trial drove a
study to a 73 N, 32.7 mm result.

* ``D2Domain`` -- a region of (rud, fe) angles. Stored as FE nodes with an RUD interval
  [rud_lo, rud_hi] at each node, linear in between: a polygon (not necessarily a box,
  not necessarily convex in RUD), in degrees, RUD ulnar positive, FE flexion positive
  (the models' input convention whatever their ``fe_sign``). ``contains``, ``clamp``
  (nearest point, Euclidean in degrees), ``to_dict``/``from_dict``. ``unbounded()``
  contains everything.
* ``conditioned_domain`` -- a region intersected with where a law is well-conditioned:
  denominator >= ``min_denominator`` (rational laws), |grad d2| <= ``max_gradient``
  mm/deg, d2 inside ``PLAUSIBLE_D2_MM``.
* ``model_domain(model)`` -- the domain of any d2 model (``model.domain`` when it has
  one; ``TwoRowD2``: the physiological range; anything else: the physiological range).

The numbers and their justification are in the constants' comments below.
"""

from __future__ import annotations

import math

import numpy as np

from misalign.d2.interface import _broadcast_angles, _raise_if_not_finite
from misalign.util._blocks import in_blocks
from misalign.util._errors import InputError
from misalign.wrist import _chain as wrist

__all__ = ["D2Domain", "PLAUSIBLE_D2_MM", "PROTOCOL_FE_DEG", "PROTOCOL_RUD_BAND_DEG",
           "PHYSIOLOGICAL_FE_DEG", "PHYSIOLOGICAL_RUD_DEG", "CONDITIONING_MIN_DENOMINATOR",
           "CONDITIONING_MAX_GRADIENT_MM_PER_DEG", "conditioned_domain", "data_hull_domain",
           "model_domain"]

# Plausible d2 (mm), refused outside whatever the policy. d2 is the distance along the
# radius' long axis X0 from the origin {0} -- on the radius' articular surface of the
# lunate fossa -- to the centre of wrist rotation, which the paper puts "within the
# capitate". 0 mm is the radius' own joint surface: a centre proximal of it would sit
# inside the radius, where no carpal joint exists. 40 mm is about the distal end of
# the capitate (lunate ~15-18 mm + capitate ~20-25 mm proximodistally): beyond it the
# "centre" would be in the third metacarpal, which the paper says does not move
# relative to the capitate. The paper's own numbers sit well inside: eq. (fit_d) gives
# 15.9-20.7 mm over the protocol (Fig. d2fit / Fig. fit: roughly 10-25 mm), and its
# validation residuals of -12...+10 mm around that put measured d2 at ~4-31 mm.
# OpenSim's two-row wrist (misalign.d2.two_row) has its radiocarpal centre at 8 mm and
# its midcarpal centre at 28 mm, i.e. both rows' centres in [0, 40].
PLAUSIBLE_D2_MM = (0.0, 40.0)

# The paper's protocol: 10 deg extension to 30 deg flexion (FE flexion-positive, the
# input convention of every model; "extension-positive" in RationalD2 only says how
# the coefficients read the angle, fe_sign = -1, not how the caller passes it).
PROTOCOL_FE_DEG = (-10.0, 30.0)
# RUD was not controlled, only coupled to FE (dart-thrower's motion, forearm fixed);
# the paper gives no RUD range. The band covers the coupling of misalign.trajectory.cohort at
# 3 SD (offset 2 +- 1.5 deg, 0.10 +- 0.04 deg ulnar per deg of flexion, drift ~1 deg:
# about -6.6 deg at 10 deg extension, +15 deg at 30 deg flexion) with the radial side
# widened to -10. The conditioning below cuts it much tighter near extension.
PROTOCOL_RUD_BAND_DEG = (-10.0, 15.0)
# AAOS normal range of motion (misalign.wrist._chain): the domain of models with no data.
PHYSIOLOGICAL_RUD_DEG = tuple(float(v) for v in wrist.RUD_RANGE_DEG)
PHYSIOLOGICAL_FE_DEG = tuple(float(v) for v in wrist.FE_RANGE_DEG)

# Well-conditioned: d2 within 10-26 mm (the paper's Fig. d2fit / Fig. fit range, about
# 10-25 mm, +1; tighter than the plausible range so that clamping lands where the paper
# had data, not on the valley's walls), denominator >= 0.25 of its neutral value (the margin the lsq fitter
# keeps on its data, 5x the pole guard: coefficient errors amplified at most 4x), and
# |grad d2| <= 4 mm/deg. The published law's slope at neutral is 1.76 mm/deg (RUD
# -1.75, FE -0.19); 4 mm/deg is ~2.3x that: there one degree of RUD error (the drift
# of the shipped trial) moves the centre 4 mm, a fifth of d2. On eq. (fit_d)
# extension-positive at 10 deg extension the gradient passes 4 mm/deg at 1.04 deg
# ulnar, d2 leaves 10-26 mm at 2.25 deg, the denominator falls below 0.25 at 2.05 deg
# and the valley bottom (-18.4 mm) is at 4.6 deg: the cut keeps > 1 deg of margin
# before the valley starts (the shipped trial reaches 0.18 deg ulnar there). The
# domain's ulnar limit then rises to 1.45 deg at 8 deg extension, 2.05 at 7, and the
# full band (15 deg) from 6 deg extension on; radially d2 passes 26 mm at -9.5 deg.
# The boundary is linear between FE nodes 0.1 deg apart: on a fine grid inside it
# the extremes are d2 9.96-26.05 mm, |grad| <= 4.05 mm/deg, denominator >= 0.279.
CONDITIONED_D2_MM = (10.0, 26.0)
CONDITIONING_MIN_DENOMINATOR = 0.25
CONDITIONING_MAX_GRADIENT_MM_PER_DEG = 4.0

_CONTAINS_TOLERANCE_DEG = 1e-9  # a clamped sample (on the boundary) counts as inside
_MIN_SLICE_WIDTH_DEG = 1e-6


# --------------------------------------------------------------------------- the region


class D2Domain:
    """A region of wrist angles: RUD in [rud_lo(fe), rud_hi(fe)] for FE in [fe[0], fe[-1]],
    rud_lo/rud_hi linear between the FE nodes (degrees). ``D2Domain.unbounded()``
    contains every angle; ``source`` says where the region came from."""

    def __init__(self, fe_deg, rud_lo_deg, rud_hi_deg, source=""):
        fe = np.asarray(fe_deg, dtype=float).reshape(-1)
        lo = np.asarray(rud_lo_deg, dtype=float).reshape(-1)
        hi = np.asarray(rud_hi_deg, dtype=float).reshape(-1)
        if not (fe.size == lo.size == hi.size) or fe.size < 2:
            raise InputError("D2Domain needs >= 2 FE nodes and one RUD interval per node")
        if not (np.all(np.isfinite(fe)) and np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
            raise InputError("D2Domain nodes must be finite")
        if np.any(np.diff(fe) <= 0):
            raise InputError("D2Domain FE nodes must increase strictly")
        if np.any(hi - lo < _MIN_SLICE_WIDTH_DEG):
            raise InputError("D2Domain needs rud_lo < rud_hi at every FE node")
        self.fe_deg, self.rud_lo_deg, self.rud_hi_deg = fe, lo, hi
        for a in (fe, lo, hi):
            a.setflags(write=False)
        self.source = str(source)
        self.bounded = True

    @classmethod
    def unbounded(cls, source="unbounded"):
        domain = cls.__new__(cls)
        domain.fe_deg = domain.rud_lo_deg = domain.rud_hi_deg = None
        domain.source = str(source)
        domain.bounded = False
        return domain

    @classmethod
    def box(cls, rud_deg, fe_deg, source="box"):
        """The rectangle rud_deg = (lo, hi) x fe_deg = (lo, hi)."""
        return cls(list(fe_deg), [rud_deg[0]] * 2, [rud_deg[1]] * 2, source=source)

    # geometry ---------------------------------------------------------------

    @property
    def fe_range_deg(self):
        return (float(self.fe_deg[0]), float(self.fe_deg[-1])) if self.bounded else (-math.inf, math.inf)

    def rud_interval_deg(self, fe_deg):
        """(rud_lo, rud_hi) at the given FE (deg); NaN outside the FE range."""
        fe = np.asarray(fe_deg, dtype=float)
        if not self.bounded:
            return np.full(fe.shape, -np.inf), np.full(fe.shape, np.inf)
        inside = (fe >= self.fe_deg[0]) & (fe <= self.fe_deg[-1])
        lo = np.where(inside, np.interp(fe, self.fe_deg, self.rud_lo_deg), np.nan)
        hi = np.where(inside, np.interp(fe, self.fe_deg, self.rud_hi_deg), np.nan)
        return lo, hi

    def polygon_deg(self):
        """Closed boundary (rud, fe) in degrees, counter-clockwise; (K, 2)."""
        if not self.bounded:
            raise ValueError("an unbounded domain has no boundary")
        right = np.column_stack([self.rud_hi_deg, self.fe_deg])
        left = np.column_stack([self.rud_lo_deg, self.fe_deg])[::-1]
        ring = np.vstack([right, left])
        return np.vstack([ring, ring[:1]])

    def _contains_deg(self, rud, fe):
        if not self.bounded:
            return np.ones(np.shape(rud), dtype=bool)
        tol = _CONTAINS_TOLERANCE_DEG
        fe_c = np.clip(fe, self.fe_deg[0], self.fe_deg[-1])
        lo = np.interp(fe_c, self.fe_deg, self.rud_lo_deg)
        hi = np.interp(fe_c, self.fe_deg, self.rud_hi_deg)
        return ((fe >= self.fe_deg[0] - tol) & (fe <= self.fe_deg[-1] + tol)
                & (rud >= lo - tol) & (rud <= hi + tol))

    def contains(self, rud_rad, fe_rad):
        """Boolean array (broadcast shape): the sample lies in the region (boundary
        included, to 1e-9 deg)."""
        rud, fe = _broadcast_angles(rud_rad, fe_rad)
        return self._contains_deg(np.degrees(rud), np.degrees(fe))

    def _clamp_deg(self, rud, fe):
        """Nearest point of the region (Euclidean in degrees) for 1-d arrays."""
        edges = self.polygon_deg()
        a, b = edges[:-1], edges[1:]
        ab = b - a
        ab2 = np.maximum(np.sum(ab * ab, axis=1), 1e-300)
        points = np.column_stack([rud, fe])
        out = np.empty_like(points)
        for start in range(0, len(points), 2048):
            p = points[start:start + 2048]
            t = np.clip(((p[:, None, :] - a[None]) * ab[None]).sum(-1) / ab2[None], 0.0, 1.0)
            q = a[None] + t[..., None] * ab[None]
            d2 = np.sum((q - p[:, None, :]) ** 2, axis=-1)
            k = np.argmin(d2, axis=1)
            out[start:start + 2048] = q[np.arange(len(p)), k]
        return out[:, 0], out[:, 1]

    def clamp(self, rud_rad, fe_rad):
        """(rud_rad, fe_rad) moved to the nearest point of the region (Euclidean in
        degrees of RUD and FE); samples inside are returned unchanged (bit for bit)."""
        rud, fe = _broadcast_angles(rud_rad, fe_rad)
        rud_out, fe_out = np.array(rud, dtype=float), np.array(fe, dtype=float)
        if not self.bounded:
            return rud_out, fe_out
        flat_rud, flat_fe = rud_out.reshape(-1), fe_out.reshape(-1)
        outside = ~self._contains_deg(np.degrees(flat_rud), np.degrees(flat_fe))
        if outside.any():
            r, f = self._clamp_deg(np.degrees(flat_rud[outside]), np.degrees(flat_fe[outside]))
            flat_rud[outside], flat_fe[outside] = np.radians(r), np.radians(f)
        return flat_rud.reshape(rud_out.shape), flat_fe.reshape(fe_out.shape)

    def area_deg2(self):
        if not self.bounded:
            return math.inf
        widths = self.rud_hi_deg - self.rud_lo_deg
        return float(np.sum(0.5 * (widths[1:] + widths[:-1]) * np.diff(self.fe_deg)))

    # serialisation ----------------------------------------------------------

    def to_dict(self):
        if not self.bounded:
            return {"kind": "unbounded", "source": self.source}
        return {"kind": "polygon", "source": self.source,
                "fe_deg": [float(v) for v in self.fe_deg],
                "rud_lo_deg": [float(v) for v in self.rud_lo_deg],
                "rud_hi_deg": [float(v) for v in self.rud_hi_deg]}

    @classmethod
    def from_dict(cls, data):
        if not isinstance(data, dict):
            raise InputError(f"a d2 domain must be a JSON object, got {type(data).__name__}")
        kind = data.get("kind")
        if kind == "unbounded":
            return cls.unbounded(data.get("source", "unbounded"))
        if kind == "polygon":
            try:
                return cls(data["fe_deg"], data["rud_lo_deg"], data["rud_hi_deg"],
                           source=data.get("source", ""))
            except KeyError as error:
                raise InputError(f"d2 domain is incomplete: missing {error}") from None
        raise InputError(f"unknown d2 domain kind {kind!r}")

    def __eq__(self, other):
        if not isinstance(other, D2Domain):
            return NotImplemented
        return self.to_dict() == other.to_dict()

    def __repr__(self):
        if not self.bounded:
            return f"D2Domain.unbounded(source={self.source!r})"
        return (f"D2Domain(fe {self.fe_deg[0]:g}..{self.fe_deg[-1]:g} deg, rud "
                f"{self.rud_lo_deg.min():.2f}..{self.rud_hi_deg.max():.2f} deg, "
                f"{self.fe_deg.size} nodes, source={self.source!r})")


# --------------------------------------------------------------------------- building


# The finite-difference step of the slope estimate: 0.001 deg.
_GRADIENT_STEP_RAD = math.radians(1e-3)


def _gradient_mm_per_rad(model, rud, fe, step_rad=_GRADIENT_STEP_RAD):
    gradient = getattr(model, "gradient", None)
    if gradient is not None:
        return gradient(rud, fe)
    return ((model(rud + step_rad, fe) - model(rud - step_rad, fe)) / (2 * step_rad),
            (model(rud, fe + step_rad) - model(rud, fe - step_rad)) / (2 * step_rad))


def _well_conditioned(model, rud_rad, fe_rad, min_denominator, max_gradient, plausible_mm):
    """Boolean mask of well-conditioned samples (no exception at poles)."""
    evaluate = getattr(model, "evaluate_unguarded", model)
    with np.errstate(all="ignore"):
        d2 = evaluate(rud_rad, fe_rad)
        g_rud, g_fe = _gradient_mm_per_rad(model, rud_rad, fe_rad)
        g = np.hypot(g_rud, g_fe) * (math.pi / 180.0)
        ok = np.isfinite(d2) & (d2 >= plausible_mm[0]) & (d2 <= plausible_mm[1])
        ok &= np.isfinite(g) & (g <= max_gradient)
        denominator = getattr(model, "denominator", None)
        if denominator is not None:
            ok &= denominator(rud_rad, fe_rad) >= min_denominator
    return ok


def _runs(mask):
    """[(start, stop), ...] of the runs of True."""
    padded = np.concatenate([[False], mask, [False]])
    changes = np.flatnonzero(np.diff(padded.astype(np.int8)))
    return list(zip(changes[::2].tolist(), changes[1::2].tolist()))


def _longest_run(mask):
    """(start, stop) of the longest run of True (first on ties), or None."""
    if not mask.any():
        return None
    padded = np.concatenate([[False], mask, [False]])
    changes = np.flatnonzero(np.diff(padded.astype(np.int8)))
    starts, stops = changes[::2], changes[1::2]
    k = int(np.argmax(stops - starts))
    return int(starts[k]), int(stops[k])


def conditioned_domain(model, region, *, min_denominator=CONDITIONING_MIN_DENOMINATOR,
                       max_gradient_mm_per_deg=CONDITIONING_MAX_GRADIENT_MM_PER_DEG,
                       plausible_mm=CONDITIONED_D2_MM, fe_step_deg=0.1, rud_step_deg=0.02,
                       source=None):
    """``region`` (a bounded D2Domain) intersected with where ``model`` is well-conditioned.

    At each FE node (every ``fe_step_deg`` over the region's FE range, plus its ends)
    the RUD slice is sampled every ``rud_step_deg``; the kept interval is the longest
    run of well-conditioned samples (denominator >= ``min_denominator`` for models that
    have one, |grad d2| <= ``max_gradient_mm_per_deg``, d2 in ``plausible_mm``), ends on
    samples that pass. Nodes with no such run are dropped; the longest contiguous run
    of FE nodes is kept. Raises ValueError if nothing is left.
    """
    if not region.bounded:
        raise ValueError("conditioned_domain needs a bounded region")
    f0, f1 = region.fe_range_deg
    n = max(2, int(math.ceil((f1 - f0) / fe_step_deg)) + 1)
    fe_nodes = np.linspace(f0, f1, n)
    lo_r, hi_r = region.rud_interval_deg(fe_nodes)
    width = float(np.max(hi_r - lo_r))
    m = max(3, int(math.ceil(width / rud_step_deg)) + 1)
    u = np.linspace(0.0, 1.0, m)
    rud_grid = lo_r[:, None] + (hi_r - lo_r)[:, None] * u[None, :]
    fe_grid = np.broadcast_to(fe_nodes[:, None], rud_grid.shape)
    ok = in_blocks(lambda rud, fe: _well_conditioned(model, rud, fe, min_denominator,
                                                     max_gradient_mm_per_deg, plausible_mm),
                   np.radians(rud_grid), np.radians(fe_grid))
    # Start at the node whose longest run is longest; from there follow, node by node
    # in both directions, the run that overlaps the previous node's most (so the
    # region stays one connected piece and never jumps across a pole or valley);
    # stop where no run overlaps.
    runs = [_runs(ok[i]) for i in range(n)]
    lengths = [max((b - a for a, b in r), default=0) for r in runs]
    start = int(np.argmax(lengths))
    if lengths[start] < 2:
        raise InputError(f"{getattr(model, 'name', 'd2 model')}: no well-conditioned region "
                         f"inside {region!r}")
    lo = np.full(n, np.nan)
    hi = np.full(n, np.nan)
    a, b = max(runs[start], key=lambda r: r[1] - r[0])
    lo[start], hi[start] = rud_grid[start, a], rud_grid[start, b - 1]
    for step in (1, -1):
        i = start + step
        while 0 <= i < n:
            prev_lo, prev_hi = lo[i - step], hi[i - step]
            best, best_overlap = None, 0.0
            for a, b in runs[i]:
                if b - a < 2:
                    continue
                overlap = min(prev_hi, rud_grid[i, b - 1]) - max(prev_lo, rud_grid[i, a])
                if overlap > best_overlap:
                    best, best_overlap = (a, b), overlap
            if best is None:
                break
            lo[i], hi[i] = rud_grid[i, best[0]], rud_grid[i, best[1] - 1]
            i += step
    keep = np.isfinite(lo)
    return D2Domain(fe_nodes[keep], lo[keep], hi[keep],
                    source=source or f"{region.source} & well-conditioned")


def data_hull_domain(rud_rad, fe_rad, padding_deg=3.0, fe_step_deg=0.5, source=None):
    """The convex hull of the samples (deg) grown by a square of half-side
    ``padding_deg`` (Minkowski sum), sliced every ``fe_step_deg`` of FE. Collinear or
    coincident samples fall back to their bounding box (then padded)."""
    rud = np.degrees(np.asarray(rud_rad, dtype=float).ravel())
    fe = np.degrees(np.asarray(fe_rad, dtype=float).ravel())
    _raise_if_not_finite(rud, fe, "data_hull_domain")
    if rud.size == 0:
        raise ValueError("data_hull_domain needs samples")
    points = np.column_stack([rud, fe])
    try:
        from scipy.spatial import ConvexHull
        hull = ConvexHull(points)
        ring = points[hull.vertices]
    except Exception:  # collinear/degenerate: the bounding box
        ring = np.array([[rud.min(), fe.min()], [rud.max(), fe.min()],
                         [rud.max(), fe.max()], [rud.min(), fe.max()]])
    fmin, fmax = float(fe.min()), float(fe.max())
    fine = np.linspace(fmin, fmax, max(2, int(math.ceil((fmax - fmin) / 0.05)) + 1))
    a, b = ring, np.roll(ring, -1, axis=0)
    lo_f = np.full(fine.size, np.inf)
    hi_f = np.full(fine.size, -np.inf)
    for (ra, fa), (rb, fb) in zip(a, b):
        if fa == fb:
            sel = np.isclose(fine, fa, atol=1e-12)
            values = np.array([ra, rb])
            lo_f[sel] = np.minimum(lo_f[sel], values.min())
            hi_f[sel] = np.maximum(hi_f[sel], values.max())
            continue
        lo_e, hi_e = min(fa, fb), max(fa, fb)
        sel = (fine >= lo_e) & (fine <= hi_e)
        r = ra + (fine[sel] - fa) / (fb - fa) * (rb - ra)
        lo_f[sel] = np.minimum(lo_f[sel], r)
        hi_f[sel] = np.maximum(hi_f[sel], r)
    # A slice the edges missed by rounding takes its neighbours' (hull is convex).
    bad = ~np.isfinite(lo_f)
    if bad.any():
        good = np.flatnonzero(~bad)
        lo_f[bad] = np.interp(fine[bad], fine[good], lo_f[good])
        hi_f[bad] = np.interp(fine[bad], fine[good], hi_f[good])
    n = max(2, int(math.ceil((fmax - fmin + 2 * padding_deg) / fe_step_deg)) + 1)
    nodes = np.linspace(fmin - padding_deg, fmax + padding_deg, n)
    lo = np.empty(n)
    hi = np.empty(n)
    for i, f in enumerate(nodes):
        window = (fine >= f - padding_deg - 1e-12) & (fine <= f + padding_deg + 1e-12)
        if not window.any():
            window = np.zeros(fine.size, dtype=bool)
            window[np.argmin(np.abs(fine - f))] = True
        lo[i] = lo_f[window].min() - padding_deg
        hi[i] = hi_f[window].max() + padding_deg
    hi = np.maximum(hi, lo + 2 * _MIN_SLICE_WIDTH_DEG)
    return D2Domain(nodes, lo, hi, source=source or
                    f"convex hull of {rud.size} samples padded {padding_deg:g} deg")


def physiological_region():
    return D2Domain.box(PHYSIOLOGICAL_RUD_DEG, PHYSIOLOGICAL_FE_DEG,
                        source="physiological range (AAOS)")


def protocol_region():
    return D2Domain.box(PROTOCOL_RUD_BAND_DEG, PROTOCOL_FE_DEG,
                        source="protocol (FE -10..30, RUD -10..15 deg)")


def model_domain(model):
    """The domain of validity of any d2 model.

    ``model.domain`` when the model has one (RationalD2: its data or protocol region
    intersected with its well-conditioned region; ConstantD2: unbounded); otherwise
    (TwoRowD2 and anything else) the physiological range of motion
    (misalign.wrist._chain.RUD_RANGE_DEG x FE_RANGE_DEG, AAOS: RUD -20..30, FE -70..80 deg):
    a geometric two-row wrist is smooth there and its IK needs |FE| < 90 deg.
    """
    domain = getattr(model, "domain", None)
    if isinstance(domain, D2Domain):
        return domain
    return physiological_region()
