"""Every field a granular element carries: one row each, read by everything that handles fields.

A row says what the field is (name, units, long name, tensor dimensions beyond x, y, z), how it is
obtained (measured from the cell sums, or derived from T and L by
:func:`granel.measurement.principal.derive`), how a time window combines it
(:func:`granel.measurement.time_average`), and who else carries it by default: the tracers' samples
(:mod:`granel.lagrangian.tracers`), the particles' columns in an OVITO dump
(:mod:`granel.measurement.per_particle`) and the field maps (:mod:`granel.plotting`).

Adding a field is its kernel (in :mod:`~granel.measurement.elements` for a measured one, in
:func:`~granel.measurement.principal.derive` for a derived one) and one row here;
``tests/test_fields_registry.py`` fails when a field is missing from any of these consumers or a
consumer names a field that has no row. How blocks of cells combine (volume-weighted sums, the
velocity gradient refitted) is decided on the cell sums, before any field exists: each sum of
:class:`~granel.measurement.elements.ElementSums` declares its rule, which
:func:`~granel.measurement.elements.block_sums` follows.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["ColourRange", "Field", "FIELDS", "FIELD", "VARIABLES", "PRIMARY", "WINDOW_RULES", "sampled_by_tracers",
           "exported_with_particles", "maps", "colour_range", "DEFAULT_RANGE"]

#: how a time window combines a measured field (derived fields are derived again from the averages)
WINDOW_RULES = {
    "mean": "the mean over the window's frames",
    "mean where measured": "the mean over the frames in which it was measured (NaN in none)",
    "measured in any": "1 where it was measured in at least one frame of the window",
    "rms where measured": "the root mean square over the frames in which it was measured (a fluctuation: its "
                          "squares, the variances, are what average)",
    "derived": "derived again from the window's mean T and L, never averaged itself",
}


@dataclass(frozen=True)
class ColourRange:
    """The colour limits of a field's maps, chosen once for every map that draws it
    (:func:`granel.plotting.colour_norm` turns it into a matplotlib norm for the values drawn).

    scale : "linear" or "log".
    limits : fixed (low, high); the values drawn do not move them.
    quantiles : else (low, high) quantiles of the values drawn (finite ones; ``positive``: the positive
        ones only), low None where ``decades`` sets it; high 1 is the largest value.
    decades : a log scale spans at most this many decades below its top.
    floor : the lowest low limit (the top at least twice it), for values that are all nearly zero.
    empty : the limits where no value can set them (None: the map's own).
    """

    scale: str = "linear"
    limits: tuple[float, float] | None = None
    quantiles: tuple[float | None, float] = (0.02, 0.98)
    positive: bool = False
    decades: float | None = None
    floor: float | None = None
    empty: tuple[float, float] | None = None

    def __post_init__(self):
        if self.scale not in ("linear", "log"):
            raise ValueError(f"colour range: scale must be 'linear' or 'log', got {self.scale!r}")
        if self.quantiles[0] is None and self.decades is None and self.limits is None:
            raise ValueError("colour range: a range without a low quantile needs its decades")


#: a map's colour limits where its field's row gives none: the 2 % and 98 % quantiles, linear
DEFAULT_RANGE = ColourRange()
#: |D0| and |I0|: a log scale of 3 decades below the 99 % quantile (a deforming band beside material at rest)
_RATE_RANGE = ColourRange("log", quantiles=(None, 0.99), decades=3, floor=1e-6)


@dataclass(frozen=True)
class Field:
    """One field of a granular element.

    name, units, long_name : what it is (units in granel's system: d, m, g, tau).
    dims : tensor dimensions after (x, y, z): ``("i",)`` a vector, ``("i", "j")`` a tensor.
    measured : True for a field computed from the cell sums (a primary field); False for one derived
        from T and L.
    window : how :func:`~granel.measurement.time_average` combines it, a key of :data:`WINDOW_RULES`.
    tracer : the tracers sample it along their paths (scalar fields only).
    dump_column : its column in the particles' OVITO dump, or None (not exported).
    colour_map, map_label : its default map (matplotlib colour map, and the colour bar's label with
        units), or None (drawn with viridis and its units).
    colour_range : the colour limits of its maps (:class:`ColourRange`), or None (:data:`DEFAULT_RANGE`).
    """

    name: str
    units: str
    long_name: str
    dims: tuple[str, ...] = ()
    measured: bool = False
    window: str = "derived"
    tracer: bool = False
    dump_column: str | None = None
    colour_map: str | None = None
    map_label: str | None = None
    colour_range: ColourRange | None = None

    def __post_init__(self):
        if self.window not in WINDOW_RULES:
            raise ValueError(f"field {self.name}: window must be one of {', '.join(WINDOW_RULES)}, got {self.window!r}")
        if self.measured == (self.window == "derived"):
            raise ValueError(f"field {self.name}: a measured field needs a window rule other than 'derived', "
                             "a derived one 'derived'")
        if self.tracer and self.dims:
            raise ValueError(f"field {self.name}: tracers sample scalar fields only")


_MU_LABEL = "$\\mu = (\\sigma_1-\\sigma_3)/(\\sigma_1+\\sigma_3)$"

#: every field, in the order of a measured dataset
FIELDS = (
    Field("phi", "1", "packing fraction: exact sphere volume inside the element / element volume inside the box",
          measured=True, window="mean", tracer=True, dump_column="phi", colour_map="viridis",
          map_label="packing fraction $\\phi$", colour_range=ColourRange(limits=(0.5, 0.68))),
    Field("n_particles", "1", "number of particles whose centres lie in the element", measured=True, window="mean"),
    Field("T", "m g / d^2", "contact stress (1/V) sum dx F over the element's particles and their contacts, walls "
          "included; tension positive", ("i", "j"), measured=True, window="mean"),
    Field("T_kinetic", "m g / d^2", "kinetic stress -(1/V) sum m (v - v0)(v - v0)^T; not included in T", ("i", "j"),
          measured=True, window="mean where measured"),
    Field("p", "m g / d^2", "pressure -tr(T)/3", tracer=True, dump_column="p", colour_map="magma",
          map_label="pressure $p$ ($mg/d^2$)",
          # pressure spans decades (a few cells where frozen and moving particles grind): log scale
          colour_range=ColourRange("log", quantiles=(0.02, 1.0), positive=True, decades=4)),
    Field("T0", "m g / d^2", "deviatoric stress sym(T) + p 1", ("i", "j")),
    Field("T_asym", "1", "|skew(T)| / |sym(T)| (Frobenius): size of the antisymmetric part, a diagnostic"),
    Field("mu", "1", "Mohr-Coulomb stress ratio (sigma_1 - sigma_3)/(sigma_1 + sigma_3), sigma = eigenvalues of "
          "-sym(T)", tracer=True, dump_column="mu_mc", colour_map="coolwarm", map_label=_MU_LABEL,
          colour_range=ColourRange(limits=(0.0, 0.8))),
    Field("mu_eq", "1", "sqrt(T0:T0/2)/p"),
    Field("v0", "d / tau", "mean velocity of the element's particles", ("i",), measured=True,
          window="mean where measured"),
    Field("L", "1 / tau", "velocity gradient dv_i/dx_j, least squares of v = L (x - xbar) + v0 over the element's "
          "particles", ("i", "j"), measured=True, window="mean where measured"),
    Field("kinematics_valid", "1", "1 where L could be fitted (enough particles, not on a plane); kinematic fields "
          "are NaN elsewhere", measured=True, window="measured in any"),
    Field("dv", "d / tau", "velocity fluctuation: RMS of the particles' velocities about the element's least-squares "
          "affine fit, sqrt(sum |v - v0 - L (x - xbar)|^2 / (n - 4))", measured=True, window="rms where measured",
          tracer=True, colour_map="plasma", map_label="velocity fluctuation $\\delta v$ ($d/\\tau$)"),
    Field("granular_temperature", "d^2 / tau^2", "dv^2 / 3: the velocity fluctuation's variance per component",
          measured=True, window="mean where measured"),
    Field("dw", "1 / tau", "spin fluctuation: sample standard deviation of the particles' spins about their mean, "
          "sqrt(sum |omega - omega0|^2 / (n - 1))", measured=True, window="rms where measured"),
    Field("D", "1 / tau", "deformation rate (L + L^T)/2", ("i", "j")),
    Field("D0", "1 / tau", "deviatoric deformation rate D - tr(D)/3 1", ("i", "j")),
    Field("D0_norm", "1 / tau", "|D0| = sqrt(D0:D0) (Frobenius)", tracer=True, dump_column="d0_norm",
          colour_map="cividis", map_label="$|D_0|$ ($1/\\tau$)", colour_range=_RATE_RANGE),
    Field("gamma_dot", "1 / tau", "shear rate sqrt(2 D0:D0)"),
    Field("fluidity", "1 / tau", "operational granular fluidity g = gamma_dot / mu_eq (Kamrin & Koval 2012; mu_eq = "
          "sqrt(T0:T0/2)/p, the fluidity models' tau/p)", tracer=True, colour_map="inferno",
          map_label="fluidity $g = \\dot\\gamma/\\mu$ ($1/\\tau$)",
          colour_range=ColourRange("log", quantiles=(0.02, 0.999), positive=True, empty=(1e-4, 1.0))),
    Field("I0", "1", "normalised deformation rate |D0| d sqrt(rho_s/p)", tracer=True, dump_column="i0",
          colour_map="cividis", map_label="$|I_0|$", colour_range=_RATE_RANGE),
    Field("I0_gamma", "1", "gamma_dot d sqrt(rho_s/p): the inertial number of mu(I) rheology"),
    Field("T0_dir", "1", "unit eigenvector of T0 for its largest eigenvalue (most tensile direction), largest "
          "component positive", ("i",)),
    Field("D0_dir", "1", "unit eigenvector of D0 for its largest eigenvalue (most extensional direction), largest "
          "component positive", ("i",)),
    Field("coaxiality_angle", "degree", "angle between T0_dir and D0_dir, folded into [0, 90]", colour_map="twilight",
          map_label="angle $T_0$-$D_0$ (deg)"),
    Field("T0_dir_compressive", "1", "unit eigenvector of T0 for its smallest eigenvalue (most compressive "
          "direction: the study's maximal stress axis), largest component positive", ("i",)),
    Field("D0_dir_compressive", "1", "unit eigenvector of D0 for its smallest eigenvalue (most compressive "
          "deformation-rate direction), largest component positive", ("i",)),
    Field("coaxiality_angle_compressive", "degree", "angle between T0_dir_compressive and D0_dir_compressive, "
          "folded into [0, 90]"),
    Field("coaxiality_angle_projected", "degree", "angle between the projections on the x-z plane of "
          "T0_dir_compressive and D0_dir_compressive, folded into [0, 90]; NaN where an axis lies along y"),
    Field("coaxiality_angle_xz", "degree", "angle between the major axes of the x-z blocks of T0 and D0, folded into "
          "[0, 90]; NaN where a block is isotropic"),
)

#: the rows by name
FIELD = {f.name: f for f in FIELDS}
#: name -> (units, long name), as measured datasets carry them
VARIABLES = {f.name: (f.units, f.long_name) for f in FIELDS}
#: the fields measured directly; every other one is derived from T and L
PRIMARY = tuple(f.name for f in FIELDS if f.measured)


def sampled_by_tracers() -> tuple[str, ...]:
    """The fields the tracers sample, in the registry's order."""
    return tuple(f.name for f in FIELDS if f.tracer)


def exported_with_particles() -> tuple[tuple[str, str], ...]:
    """(field, dump column) of the fields each particle carries in an OVITO dump."""
    return tuple((f.name, f.dump_column) for f in FIELDS if f.dump_column is not None)


def colour_range(name: str) -> ColourRange:
    """The colour limits of a field's maps: its row's, or :data:`DEFAULT_RANGE` (also for a name without a
    row: a variable a user added)."""
    row = FIELD.get(name)
    return row.colour_range if row is not None and row.colour_range is not None else DEFAULT_RANGE


def maps() -> dict[str, tuple[str, str]]:
    """field -> (colour bar label with units, colour map) of the fields with a default map."""
    return {f.name: (f.map_label, f.colour_map) for f in FIELDS if f.colour_map is not None}
