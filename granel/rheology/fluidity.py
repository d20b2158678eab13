"""The nonlocal granular fluidity model on a grid of granular elements: local fluidity, Laplacian, fit, solution.

The model (Kamrin & Koval 2012; Henann & Kamrin 2013, in the form docs/fluidity.md gives with its sources):

    g = gamma_dot / mu                                  the fluidity, measured (granel's ``fluidity`` field)
    g_loc(mu, p) = sqrt(p / (rho_s d^2)) (mu - mu_s) / (b mu)   for mu > mu_s, 0 below
    |mu - mu_s| (g - g_loc) = A^2 d^2 lap(g)            the steady nonlocal equation, written so that nothing
                                                        divides by |mu - mu_s| (xi = A d / sqrt(|mu - mu_s|))

on the x-z grid of a quasi-2D flow's time-averaged fields (one element across the periodic y). The
Laplacian is the 5-point stencil on the elements inside the material (``mask``). At a face with no
material element beyond it (:func:`material_faces`: a wall, the floor, the free surface, an opening such
as the slit's mouth) the missing neighbour is a ghost value set by the reading of the boundary condition
(:data:`BOUNDARY_READINGS`): by default the centre's, a zero normal gradient (Henann & Kamrin's
condition). :func:`laplacian_operator` is that operator, :func:`solve_fluidity` the model's g for given
mu and p fields, :func:`fit_nonlocal` the parameters (A, mu_s, b) that best satisfy the equation on a
measured g.
Arrays in, arrays out: the study (:mod:`granel.study.fluidity`) applies them to the flows.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from .banded import band_cholesky_solve

__all__ = ["BandedLaplacian", "local_fluidity", "laplacian_matrix", "laplacian_operator", "laplacian", "material_faces",
           "solve_fluidity",
           "nonlocal_residual", "fit_nonlocal", "NonlocalFit", "FIT_METHODS", "FIT_BOUNDS", "BOUNDARY_READINGS",
           "FACE_KINDS"]


def local_fluidity(mu, p, mu_s: float, b: float, d: float = 1.0, rho_s: float = 6.0 / np.pi) -> np.ndarray:
    """g_loc = sqrt(p / (rho_s d^2)) (mu - mu_s) / (b mu) where mu > mu_s, 0 elsewhere (1/tau); NaN where
    p or mu is not finite or p <= 0. The inverse of the linear local law mu = mu_s + b I."""
    mu, p = np.asarray(mu, float), np.asarray(p, float)
    with np.errstate(invalid="ignore", divide="ignore"):
        ok = np.isfinite(mu) & np.isfinite(p) & (p > 0) & (mu > 0)
        g = np.where(mu > mu_s, np.sqrt(np.where(ok, p, 0.0) / (rho_s * d * d)) * (mu - mu_s) / (b * mu), 0.0)
    return np.where(ok, g, np.nan)


#: the boundary conditions on g at the material's faces (docs/fluidity.md), each a reading of the papers:
#: ``zero-gradient``: n.grad(g) = 0 at every face (Henann & Kamrin's recommendation, the default);
#: ``outflow``: as zero-gradient, except beyond an opening the material leaves through (the slit's mouth) g is
#: the DEM's measured value there; ``walls-zero``: g = 0 on the side walls and the floor (a no-flow wall, as some
#: implementations choose), zero gradient at the free surface and the openings
BOUNDARY_READINGS = ("zero-gradient", "outflow", "walls-zero")
#: what lies beyond a face of the material (:func:`material_faces`)
FACE_KINDS = ("wall", "floor", "surface", "opening")


def material_faces(mask: np.ndarray, g_beyond: np.ndarray | None = None) -> list[tuple]:
    """The faces of the material on the (nx, nz) grid: (i, k, a, c, axis, kind) for each masked element (i, k)
    whose neighbour (a, c) across the face is outside the grid or not material; axis 0 is x, 1 is z.

    kind: ``wall`` beyond the grid in x; ``floor`` below the grid; ``surface`` above the grid, or a neighbour
    with no material above it in its column (the free surface, a crater's side); otherwise the neighbour lies
    under material: ``opening`` where ``g_beyond`` (the measured g) is finite and positive there, material
    that flows but is not dense (the slit's mouth), else ``floor`` (below) or ``wall`` (beside: a pusher)."""
    mask = np.asarray(mask, bool)
    nx, nz = mask.shape
    # material above (a, c): any masked element in column a at c' > c
    above = np.zeros_like(mask)
    above[:, :-1] = np.flip(np.cumsum(np.flip(mask[:, 1:], axis=1), axis=1), axis=1) > 0
    faces = []
    for (i, k) in zip(*np.nonzero(mask)):
        for di, dk in ((1, 0), (-1, 0), (0, 1), (0, -1)):
            a, c = i + di, k + dk
            axis = 0 if di else 1
            if not 0 <= a < nx:
                kind = "wall"
            elif c < 0:
                kind = "floor"
            elif c >= nz:
                kind = "surface"
            elif mask[a, c]:
                continue
            elif not above[a, c]:
                kind = "surface"
            elif g_beyond is not None and np.isfinite(g_beyond[a, c]) and g_beyond[a, c] > 0:
                kind = "opening"
            else:
                kind = "floor" if dk == -1 else "wall"
            faces.append((int(i), int(k), int(a), int(c), axis, kind))
    return faces


def laplacian_operator(mask: np.ndarray, dx: float, dz: float, boundary: str = "zero-gradient",
                       g_beyond: np.ndarray | None = None):
    """The 5-point Laplacian (1/d^2) on the elements where ``mask`` (nx, nz) is True, with the boundary
    condition ``boundary`` (:data:`BOUNDARY_READINGS`) at the material's faces, as the affine map
    lap(g) = M g + c: (M, a sparse CSR matrix over the masked elements in C order of their (x, z) indices;
    c, an array). At a face the missing neighbour is a ghost value: the centre's (zero gradient, to second
    order), minus the centre's (g = 0 on the face), or the measured g beyond (an ``outflow`` opening;
    ``g_beyond`` (nx, nz) is read there only)."""
    from scipy import sparse

    mask = np.asarray(mask, bool)
    if mask.ndim != 2:
        raise InputError(f"laplacian_operator: mask must be (nx, nz), got shape {mask.shape}")
    if boundary not in BOUNDARY_READINGS:
        raise InputError(f"laplacian_operator: boundary must be one of {BOUNDARY_READINGS}, got {boundary!r}")
    if boundary == "outflow" and g_beyond is None:
        raise InputError("laplacian_operator: the outflow reading needs g_beyond, the measured g on the grid")
    index = -np.ones(mask.shape, np.int64)
    n = int(mask.sum())
    index[mask] = np.arange(n)
    inv_h2 = (1.0 / (dx * dx), 1.0 / (dz * dz))
    diag = np.zeros(n)
    rows, cols, vals = [], [], []
    for axis, (di, dk) in ((0, (1, 0)), (0, (-1, 0)), (1, (0, 1)), (1, (0, -1))):
        here = np.zeros_like(mask)
        there = np.zeros_like(mask)
        sl_here = (slice(0, mask.shape[0] - di) if di > 0 else slice(-di, None),
                   slice(0, mask.shape[1] - dk) if dk > 0 else slice(-dk, None))
        sl_there = (slice(di, None) if di > 0 else slice(0, mask.shape[0] + di),
                    slice(dk, None) if dk > 0 else slice(0, mask.shape[1] + dk))
        here[sl_here] = mask[sl_here] & mask[sl_there]  # (i, k) whose neighbour (i + di, k + dk) is material
        there[sl_there] = here[sl_here]
        rows.append(index[here])
        cols.append(index[there])
        vals.append(np.full(int(here.sum()), inv_h2[axis]))
        np.add.at(diag, index[here], -inv_h2[axis])
    const = np.zeros(n)
    values = None if g_beyond is None else np.asarray(g_beyond, float)
    faces = [] if boundary == "zero-gradient" else material_faces(mask, values if boundary == "outflow" else None)
    for (i, k, a, c, axis, kind) in faces:  # the zero gradient: every ghost is the centre, nothing to add
        me = index[i, k]
        if boundary == "walls-zero" and kind in ("wall", "floor"):
            diag[me] -= 2.0 * inv_h2[axis]  # ghost = -centre: g = 0 on the face
        elif boundary == "outflow" and kind == "opening":
            diag[me] -= inv_h2[axis]  # ghost = the measured g beyond
            const[me] += values[a, c] * inv_h2[axis]
    rows.append(np.arange(n))
    cols.append(np.arange(n))
    vals.append(diag)
    matrix = sparse.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n))
    return matrix, const


def laplacian_matrix(mask: np.ndarray, dx: float, dz: float):
    """The 5-point Laplacian (1/d^2) on the elements where ``mask`` (nx, nz) is True, as a sparse CSR matrix
    over them in C order of their (x, z) indices, with a zero normal gradient at every face that has no
    masked neighbour beyond it (the neighbour's value taken as the centre's, so that face adds nothing):
    :func:`laplacian_operator`'s ``zero-gradient`` reading, which has no constant part."""
    return laplacian_operator(mask, dx, dz)[0]


def laplacian(g: np.ndarray, mask: np.ndarray, dx: float, dz: float, boundary: str = "zero-gradient",
              g_beyond: np.ndarray | None = None) -> np.ndarray:
    """lap(g) (1/tau/d^2) on the masked elements of the (nx, nz) field ``g``, NaN elsewhere
    (:func:`laplacian_operator`, with its ``boundary`` reading); NaN where g or a neighbour it uses is NaN."""
    g = np.asarray(g, float)
    matrix, const = laplacian_operator(mask, dx, dz, boundary, g_beyond)
    out = np.full(g.shape, np.nan)
    out[mask] = matrix @ g[mask] + const
    return out


class BandedLaplacian:
    """A symmetric Laplacian (:func:`laplacian_operator`'s M) held as the upper band of its matrix with the
    unknowns in reverse Cuthill-McKee order, so that the model's system |mu - mu_s| - A^2 d^2 M, symmetric
    positive definite, is solved by a banded Cholesky factorisation (:meth:`solve`): about a tenth of a
    sparse LU's time on the paper tall silo's 900 elements (bandwidth 21 against the 45 of the elements'
    (x, z) order), where a fit solves hundreds of times (benchmarks/bench_analysis_memory.py)."""

    def __init__(self, matrix):
        from scipy.sparse.csgraph import reverse_cuthill_mckee

        matrix = matrix.tocsr()
        self.order = np.asarray(reverse_cuthill_mckee(matrix, symmetric_mode=True), np.int64)
        coo = matrix[self.order][:, self.order].tocoo()
        upper = coo.col >= coo.row
        self.bandwidth = int((coo.col - coo.row)[upper].max(initial=0))
        self.n = matrix.shape[0]
        self.band = np.zeros((self.bandwidth + 1, self.n))
        self.band[self.bandwidth + coo.row[upper] - coo.col[upper], coo.col[upper]] = coo.data[upper]
        self.matrix = matrix

    @staticmethod
    def symmetric(matrix, rtol: float = 1e-12) -> bool:
        """Whether ``matrix`` (sparse) is symmetric to ``rtol`` of its largest entry."""
        diff = abs(matrix - matrix.T)
        return diff.nnz == 0 or float(diff.max()) <= rtol * float(abs(matrix).max())

    def solve(self, diagonal: np.ndarray, a2: float, rhs: np.ndarray) -> np.ndarray:
        """x of (diag(``diagonal``) - a2 M) x = ``rhs``: Cholesky on the band
        (:func:`granel.rheology.banded.band_cholesky_solve`); a sparse LU where the system is not positive
        definite (no element off the yield, |mu - mu_s| = 0 everywhere)."""
        system = -a2 * self.band
        system[-1] += diagonal[self.order]
        solved = band_cholesky_solve(np.ascontiguousarray(system.T), np.ascontiguousarray(rhs[self.order], float))
        if solved.size == 0:
            from scipy import sparse
            from scipy.sparse.linalg import spsolve
            return spsolve((sparse.diags(diagonal) - a2 * self.matrix).tocsc(), rhs)
        x = np.empty(self.n)
        x[self.order] = solved
        return x


def solve_fluidity(mu, p, mask, dx: float, dz: float, A: float, mu_s: float, b: float, d: float = 1.0,
                   rho_s: float = 6.0 / np.pi, boundary: str = "zero-gradient", g_beyond=None,
                   operator=None) -> np.ndarray:
    """The model's steady fluidity on the masked elements: the solution of
    |mu - mu_s| g - A^2 d^2 lap(g) = |mu - mu_s| g_loc(mu, p), with the ``boundary`` reading at the
    material's faces (:func:`laplacian_operator`; default a zero normal gradient). (nx, nz) arrays in; g
    (1/tau) out, NaN outside ``mask``. ``operator``: :func:`laplacian_operator`'s (M, c) for this mask and
    boundary, where already made (a fit solves many times on one mask); M may be a
    :class:`BandedLaplacian` (a fit's: solved by banded Cholesky)."""
    from scipy import sparse
    from scipy.sparse.linalg import spsolve

    mu, p, mask = np.asarray(mu, float), np.asarray(p, float), np.asarray(mask, bool)
    if not np.all(np.isfinite(mu[mask]) & np.isfinite(p[mask])):
        raise InputError("solve_fluidity: mu and p must be finite on every masked element")
    dmu = np.abs(mu[mask] - mu_s)
    g_loc = local_fluidity(mu[mask], p[mask], mu_s, b, d, rho_s)
    lap, const = operator if operator is not None else laplacian_operator(mask, dx, dz, boundary, g_beyond)
    a2 = A * A * d * d
    g = np.full(mask.shape, np.nan)
    rhs = dmu * g_loc + a2 * const
    if isinstance(lap, BandedLaplacian):
        g[mask] = lap.solve(dmu, a2, rhs)
    else:
        g[mask] = spsolve((sparse.diags(dmu) - a2 * lap).tocsc(), rhs)
    return g


def nonlocal_residual(g, mu, p, mask, dx, dz, A, mu_s, b, d=1.0, rho_s=6.0 / np.pi, boundary="zero-gradient",
                      g_beyond=None) -> np.ndarray:
    """|mu - mu_s| (g - g_loc) - A^2 d^2 lap(g) on the masked elements (the equation's residual, 1/tau; NaN
    elsewhere), lap with the ``boundary`` reading. With A = 0 it is the local law's residual in the same form."""
    dmu = np.abs(np.asarray(mu, float) - mu_s)
    g_loc = local_fluidity(mu, p, mu_s, b, d, rho_s)
    return dmu * (np.asarray(g, float) - g_loc) - (A * A * d * d) * laplacian(g, mask, dx, dz, boundary, g_beyond)


#: the two ways of fitting the model to a measured g (docs/fluidity.md): the equation's residual with the
#: measured g's Laplacian, or the model's solution against the measured g
FIT_METHODS = ("equation", "solution")
#: (low, high) of A, mu_s and b in the fit
FIT_BOUNDS = ((0.0, 20.0), (1e-3, 2.0), (1e-3, 50.0))


@dataclass(frozen=True)
class NonlocalFit:
    """The parameters of the nonlocal model fitted to measured fields, and how well it does against the
    local law fitted the same way (A = 0, its own mu_s and b).

    ``method``: ``equation`` (the residual of :func:`nonlocal_residual` with the measured g's Laplacian,
    relative to the RMS of |mu - mu_s| g) or ``solution`` (:func:`solve_fluidity`'s g against the measured
    g, relative to the RMS of g). ``rms_nonlocal`` and ``rms_local`` are each model's relative RMS
    residual over the fitted elements (1: no better than g = 0); ``local`` holds the local law's
    (mu_s, b); ``n`` elements were fitted; ``boundary``: the reading of the boundary condition on g."""

    method: str
    A: float
    mu_s: float
    b: float
    rms_nonlocal: float
    rms_local: float
    local: tuple[float, float]
    n: int
    boundary: str = "zero-gradient"


def fit_nonlocal(g, mu, p, mask, dx: float, dz: float, d: float = 1.0, rho_s: float = 6.0 / np.pi,
                 start=(0.5, 0.38, 0.9), fit_mask=None, method: str = "solution", boundary: str = "zero-gradient",
                 g_beyond=None) -> NonlocalFit:
    """(A, mu_s, b) fitted by least squares to the measured fluidity ``g`` on the elements of
    ``fit_mask`` (default ``mask``) where g, mu and p are finite, A >= 0, 0 < mu_s < 2, b > 0, from
    ``start``; the local law fitted the same way with A = 0.

    ``method="solution"`` (default): the model's g (:func:`solve_fluidity` on the whole ``mask``, from
    the measured mu and p) against the measured g; noise in the measured g stays in the residual, not in
    the model. ``method="equation"``: the equation's residual with the measured g and its Laplacian;
    exact on noiseless fields, but noise in g enters its Laplacian (amplified by 20/h^4 in variance) and
    correlates with the residual's other term, which biases A low (tests/test_fluidity.py measures it).
    ``boundary`` and ``g_beyond``: the boundary condition on g (:func:`laplacian_operator`), the same in
    both methods; ``g_beyond`` defaults to ``g`` itself (its values outside ``mask`` are the openings')."""
    from scipy.optimize import least_squares

    if method not in FIT_METHODS:
        raise InputError(f"fit_nonlocal: method must be one of {FIT_METHODS}, got {method!r}")
    g, mu, p = (np.asarray(a, float) for a in (g, mu, p))
    mask = np.asarray(mask, bool) & np.isfinite(g) & np.isfinite(mu) & np.isfinite(p) & (p > 0)
    fit = mask if fit_mask is None else (np.asarray(fit_mask, bool) & mask)
    beyond = g if g_beyond is None else np.asarray(g_beyond, float)
    operator = laplacian_operator(mask, dx, dz, boundary, beyond)
    lap_g = np.full(g.shape, np.nan)
    lap_g[mask] = operator[0] @ g[mask] + operator[1]
    if BandedLaplacian.symmetric(operator[0]):  # every reading's M is (tests/test_fluidity.py)
        operator = (BandedLaplacian(operator[0]), operator[1])
    if method == "equation":
        fit = fit & np.isfinite(lap_g)
    if fit.sum() < 4:
        raise InputError(f"fit_nonlocal: {int(fit.sum())} elements with g, mu and p; 4 or more needed")
    scale = float(np.sqrt(np.mean(g[fit] ** 2))) or 1.0  # fixed, so the objective is a plain sum of squares

    def residual(A, mu_s, b):
        if method == "solution":
            model = solve_fluidity(mu, p, mask, dx, dz, A, mu_s, b, d, rho_s, operator=operator) if A > 0 else \
                local_fluidity(mu, p, mu_s, b, d, rho_s)
            return (model[fit] - g[fit]) / scale
        dmu = np.abs(mu[fit] - mu_s)
        return (dmu * (g[fit] - local_fluidity(mu[fit], p[fit], mu_s, b, d, rho_s)) - A * A * d * d * lap_g[fit]) / scale

    lo, hi = [b[0] for b in FIT_BOUNDS], [b[1] for b in FIT_BOUNDS]
    local = _polish(lambda q: residual(0.0, *q),
                    least_squares(lambda q: residual(0.0, *q), np.asarray(start[1:], float), bounds=(lo[1:], hi[1:]),
                                  x_scale=[0.1, 0.5]), lo[1:], hi[1:])
    # the nonlocal model holds the local law (A = 0): started from ``start`` and from the local fit, the better
    # of the two, so that it never does worse than the local law by stopping in another minimum
    tries = [least_squares(lambda q: residual(*q), np.clip(np.asarray(x0, float), lo, hi), bounds=(lo, hi),
                           x_scale=[0.5, 0.1, 0.5]) for x0 in (start, (0.05, *local[0]))]
    (A, mu_s, b), nonlocal_fun = _polish(lambda q: residual(*q), min(tries, key=lambda r: r.cost), lo, hi)
    A, mu_s, b = float(A), float(mu_s), float(b)

    def relative(r, mu_s_):
        weight = np.abs(mu[fit] - mu_s_) if method == "equation" else 1.0
        ref = np.sqrt(np.mean((weight * g[fit] / scale) ** 2))
        return float(np.sqrt(np.mean(r * r)) / ref) if ref > 0 else float("nan")

    return NonlocalFit(method, A, mu_s, b, relative(nonlocal_fun, mu_s), relative(local[1], float(local[0][0])),
                       (float(local[0][0]), float(local[0][1])), int(fit.sum()), boundary)


def _polish(residual, start, lo, hi) -> tuple[np.ndarray, np.ndarray]:
    """A Nelder-Mead search (within the bounds) from ``start``, a least-squares result (its point and
    residual), kept where it lowers the sum of squares: (the parameters, their residual).

    The objective has a kink wherever mu_s crosses an element's mu (|mu - mu_s| and g_loc switch there),
    and a gradient step can stall at one short of the minimum: measured on a synthetic silo, A 0.77 for
    a true 0.7 (tests/test_fluidity.py)."""
    from scipy.optimize import minimize

    x, r0 = start.x, start.fun  # least_squares keeps x within the bounds
    cost0 = float(np.sum(r0 ** 2))
    found = minimize(lambda q: float(np.sum(residual(q) ** 2)), x, method="Nelder-Mead", bounds=list(zip(lo, hi)),
                     options={"xatol": 1e-5, "fatol": 1e-8 * cost0 + 1e-18, "maxfev": 100 * len(x)})
    if found.fun < cost0:
        return found.x, residual(found.x)
    return x, r0
