"""What the study gives and what granel assumes where it is silent: one row per parameter of the
reproduction, its value in this run (from the flows' scenarios, as the runs recorded them), and where
the value comes from. The report prints them (:func:`assumptions_rows`); numbers.json keeps them
(``assumptions``)."""

from __future__ import annotations

import json

__all__ = ["assumptions_of", "assumptions_rows", "ASSUMPTION_HEADER"]

ASSUMPTION_HEADER = ["parameter", "value in this run", "the study", "source of granel's value"]

#: friction and time step: the team's physics page (../shared/PHYSICS.md) lists them among "the parameters
#: of the paper"; a reading of the study's text (issue 35) finds neither. Both are said, neither claimed.
_DISPUTED = ("not found in the study's text by issue 35's reading; granel's physics page lists it among the "
             "paper's parameters: unverified here, so an assumption")


def _scenario(run_metadata: dict) -> dict:
    s = (run_metadata or {}).get("scenario") or {}
    return json.loads(s) if isinstance(s, str) else dict(s)


def assumptions_of(run_metadata: dict, plan) -> list[dict]:
    """The rows for one flow's run (``run_metadata``: the run's metadata, whose ``scenario`` the
    simulation recorded) and the analysis ``plan``; empty where the run records no scenario (an import)."""
    s = _scenario(run_metadata)
    if not s:
        return []
    m, p, o = s.get("material", {}), s.get("protocol", {}), s.get("output", {})
    rows = [
        ("normal stiffness k_n", f"{m.get('kn'):g} m g/d", "given (2e5)", "the study"),
        ("tangential stiffness k_t", f"{m.get('kt'):.6g} m g/d", "given (2/7 k_n)", "the study"),
        ("damping gamma_n, gamma_t", f"{m.get('gamma_n'):g}, {m.get('gamma_t'):g} sqrt(g/d)", "given (50)", "the study"),
        ("particle friction mu_p", f"{m.get('mu_particles'):g}", "not given (see source)", _DISPUTED),
        ("wall friction mu_w", f"{m.get('mu_walls'):g}", "not given (see source)", _DISPUTED),
        ("time step", f"{m.get('dt'):g} tau", "not given (see source)", _DISPUTED),
        ("fill", p.get("fill", "?") + (" (a frictionless gas settled, then friction)" if p.get("fill") == "fast" else ""),
         "poured", "granel's default fill; the study pours (granel reproduce --fill pour; docs/reproduce.md compares "
         "them)" if p.get("fill") != "pour" else "the study's protocol"),
        ("snapshot interval", f"{o.get('snapshot_interval'):g} tau", "not given as a time",
         "granel's; the study's 20-snapshot window is read as 20 of these snapshots"),
        ("|D0| threshold of the coaxiality", f"{plan.coaxiality_threshold:g} /tau", "not given",
         "granel's; every reading is shown at 0.005-0.5/tau"),
        ("inside the packing", "2.5d cells with phi > 0.5", "not given", "granel's"),
        ("Lagrangian elements", "5d x 8d x 5d, seeded on a 5d lattice", "5d x 8d x 5d", "the study (the lattice is granel's)"),
        ("steady window", "the longest interval whose rate (the protocol's steady signal) stays constant within "
         "the plan's tolerance", "not given", "granel's (granel.statistics.steady)"),
    ]
    return [{"parameter": a, "value": b, "study": c, "source": d} for a, b, c, d in rows]


def assumptions_rows(assumptions: list[dict] | None) -> list[list[str]]:
    """The report's table rows of :func:`assumptions_of`."""
    return [[r["parameter"], r["value"], r["study"], r["source"]] for r in assumptions or []]
