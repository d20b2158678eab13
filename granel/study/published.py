"""The study's published values, each with where it comes from.

Rycroft, Kamrin & Bazant, "Defining and testing a granular continuum element"
(2008; J. Mech. Phys. Solids 2009), as summarised in docs/physics.md. The
sources name the study's figure or the part of its text. The reproduction
(``granel reproduce``) sets granel's measurements beside these; nothing here
is used as a pass mark. Values are in granel's units (d, m, tau = sqrt(d/g)).
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["Published", "STUDY", "JOP_FORTERRE_POULIQUEN_2006", "publish"]


@dataclass(frozen=True)
class Published:
    """One published number: its value (or range), units, and source."""

    name: str
    value: float | tuple[float, float]
    units: str
    source: str
    note: str = ""


#: the study's values by key (the rows of the numbers table may add their own: :func:`publish`)
STUDY = {
    "bulk_phi": Published("initial bulk packing fraction", 0.635, "1", "text, the packings before flow"),
    "mu_range": Published("mu inside the packing", (0.2, 0.6), "1", "figs. 2 and 3 and their discussion",
                          "mu varies over this range, so incipient yield everywhere fails"),
    "coaxiality_instantaneous": Published("mean T0-D0 principal-direction angle, instantaneous, 5d boxes", 12.0,
                                          "degree", "fig. 4 and its discussion", "no |D0| threshold is given"),
    "coaxiality_window20": Published("mean T0-D0 principal-direction angle, 20-snapshot window, 5d boxes", 6.7,
                                     "degree", "text, time-averaged coaxiality", "no |D0| threshold is given"),
    "phi_I0_intercept": Published("phi at |I0| = 0 in the phi-|I0| collapse", 0.635, "1", "fig. 5"),
    "phi_I0_slope": Published("slope of the phi-|I0| fit", 0.123, "1", "fig. 5",
                              "printed as |I0| = 0.123 (phi - 0.635), which cannot hold for phi < 0.635; its "
                              "readings are |I0| = 0.123 (0.635 - phi) and phi = 0.635 - 0.123 |I0|; the norm "
                              "of D0 (Frobenius or gamma_dot) is not stated"),
    "dilation_mu": Published("mu at which failing Lagrangian elements start to dilate", 0.6, "1",
                             "fig. 6", "the top of the inverted U in (phi, mu)"),
}



def publish(key: str, value: Published) -> Published:
    """Add a published value to :data:`STUDY` (a row of the numbers table declares the values it compares
    with: :func:`granel.study.table.table_rows`); a key already there with another value is refused."""
    if key in STUDY and STUDY[key] != value:
        raise ValueError(f"the study's value {key!r} is published twice, as {STUDY[key]} and as {value}; "
                         "give the new one a key of its own")
    STUDY[key] = value
    return value


#: the local mu(I) rheology of glass beads, for context only: mu(I) = mu_s + (mu_2 - mu_s) / (I_0 / I + 1)
JOP_FORTERRE_POULIQUEN_2006 = {
    "mu_s": Published("mu_s", 0.38, "1", "Jop, Forterre & Pouliquen, Nature 441 (2006) 727"),
    "mu_2": Published("mu_2", 0.64, "1", "Jop, Forterre & Pouliquen, Nature 441 (2006) 727"),
    "I_0": Published("I_0", 0.279, "1", "Jop, Forterre & Pouliquen, Nature 441 (2006) 727"),
}
