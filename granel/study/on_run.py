"""``granel study``: the study's tests on any run file, simulated by granel or imported from LAMMPS or LIGGGHTS.

The same pipeline as ``granel reproduce`` (:class:`granel.study.pipeline.Pipeline`: its stages, in its
order, with the same analysis), applied to one run read from its file instead of three simulated flows::

    DIR/measure/    cells.nc (2.5d cells), boxes.nc (5d boxes), every frame
    DIR/tracers/    tracers.nc (Lagrangian elements from the run's first frame)
    DIR/sizes/      sizes.json (the element-size study)
    DIR/analysis/   numbers.json
    DIR/figures/    every figure as PNG
    DIR/report.html, DIR/report.md, DIR/numbers.json

Each stage is reused while its inputs (the run's index, the options, granel's version) are unchanged.
What the study's own flows have and a user's may not is asked for, not guessed:

* the flow (``--flow``): ``drain`` (the steady window from the discharge: particles leaving),
  ``push`` and ``shear`` (from the mean speed; a push's moving boundary is left out only where
  granel simulated it), or ``auto``: drain where the particle count falls by 1 % or more, else shear;
* the steady window (``--steady``): detected, or given as T0:T1 (tau);
* the container (``--container``): the run's (an imported run keeps the one it was imported with),
  given, or inferred from the wall contacts;
* no arrest (unless granel's scenario had one): tracers run to the end, and the dilation of
  Lagrangian elements is measured from the run's first frame;
* a run without contact forces gets the kinematic tests (velocity gradient, |D0|, tracers, strain),
  and the report says that the stress tests need contacts.
"""

from __future__ import annotations

import json
import math
import time
import warnings
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ..errors import InputError, MissingInputError
from ..files.publish import write_atomically
from ..model.container import Container
from ..model.flows import FLOW_PROTOCOLS, FlowProtocol, flow_protocol
from .analysis import rate_frames
from .drawing import missing_figures
from .element_steps import FlowFiles
from .pipeline import Pipeline, Reporter, StudiedFlow
from .plans import PLANS, Plan
from .stages import FolderLock

__all__ = ["study", "Shear", "FLOW_CHOICES", "flow_of", "rising_group", "study_plan", "MARKER"]

#: the file that marks a folder as a study's
MARKER = "study.json"
#: ``--flow auto`` takes a run as a drain when its particle count falls by this fraction or more
DRAINING = 0.01
#: the key the studied run's flow has in numbers.json
KEY = "run"


class Shear(FlowProtocol):
    """A flow granel did not drive and that loses no particles (a shear cell, a chute, a mixer): its
    steady window is found on the mean particle speed. Analysis only: granel does not simulate it."""

    name = "shear"
    description = "a flow with no discharge: steady by the mean particle speed"

    def start(self, engine, scenario) -> None:
        raise InputError("protocol.flow 'shear' is for runs granel studies (granel study --flow shear), not one "
                         "it simulates: simulate drain or push")


#: ``granel study --flow``: auto, every flow protocol granel simulates (:data:`FLOW_PROTOCOLS`), and shear
FLOW_CHOICES = ("auto", *FLOW_PROTOCOLS, Shear.name)


def flow_of(run, choice: str, steady_given: bool = False, scenario=None) -> tuple[FlowProtocol, str]:
    """The flow protocol of a run for ``--flow choice``, and why it was chosen. ``auto`` takes the run's
    own protocol where granel simulated it (``scenario``, the run's; unless it drains and the run loses no
    particle), else a drain where the particle count falls by :data:`DRAINING` or more and a shear flow
    otherwise. A protocol the run contradicts is refused (:class:`InputError`, naming what was measured):
    one with a moving boundary (push) on a run whose particle count falls by :data:`DRAINING` or more
    while no group of particles rises together as a pusher would (:func:`rising_group`), one that drains
    (its container has the slit) on a run that loses no particle (where the steady window is given,
    ``--steady``, only a warning: the window does not come from the discharge)."""
    if choice not in FLOW_CHOICES:
        raise InputError(f"--flow {choice!r}: expected one of {', '.join(FLOW_CHOICES)}")
    counts = np.asarray(run.particle_counts)
    lost = int(counts[0] - counts.min()) if len(counts) else 0
    draining = bool(len(counts)) and lost >= max(1, DRAINING * counts[0])
    if choice == Shear.name:
        return Shear(), "given (--flow shear): steady window from the mean particle speed"
    if choice == "auto" and scenario is not None and not (scenario.flow_protocol().has_slit and lost == 0):
        own = scenario.flow_protocol()
        return own, f"auto: the run's own scenario (protocol.flow = {own.name})"
    given = flow_protocol(choice) if choice in FLOW_PROTOCOLS else None
    if given is not None and given.moving_boundary and draining:
        rising, looked = rising_group(run)
        if rising == 0:
            raise InputError(f"--flow push: the particle count falls from {int(counts[0])} to {int(counts.min())} "
                             f"({lost} particles, {100 * lost / counts[0]:.0f} %, leave the run) and no group of "
                             f"particles is rising together as a pusher's floor would (none in the {looked} frames "
                             "looked at): this run is a discharge; use --flow drain (or --flow auto)")
    if given is not None and given.has_slit and lost == 0 and len(counts):
        text = (f"--flow {choice}: the particle count stays at {int(counts[0])} in all {len(counts)} frames (no "
                "particle leaves the run), so there is no discharge to find the steady window on")
        if not steady_given:
            raise InputError(f"{text}; use --flow shear (steady by the mean particle speed) or --flow push, or "
                             "give the window with --steady T0:T1")
        warnings.warn(f"{text}; the steady window given (--steady) is used as it is")
    if given is not None:
        return given, f"given (--flow {choice})"
    if draining:
        return flow_protocol("drain"), (f"auto: the particle count falls from {int(counts[0])} to {int(counts[-1])}, "
                                        "so the steady window comes from the discharge")
    return Shear(), (f"auto: the particle count stays at {int(counts[0]) if len(counts) else 0} (no discharge), so "
                     "the steady window comes from the mean particle speed")


#: a pusher's floor: at least this many particles (and 0.5 % of them) moving upward with one velocity
RISING_GROUP = 5


def rising_group(run, n_frames: int = 6) -> tuple[int, int]:
    """The largest group of particles that move upward with one and the same velocity (a pusher's
    floor, a moving wall made of particles: LAMMPS ``fix move``, granel's push) in up to ``n_frames``
    frames spread over the run, and how many frames were looked at; 0 where no group has
    :data:`RISING_GROUP` particles and 0.5 % of the frame's."""
    frames = np.unique(np.linspace(0, len(run) - 1, min(n_frames, len(run))).round().astype(int))
    largest = 0
    for k in frames:
        v = np.asarray(run[int(k)].v, dtype=float)
        up = v[:, 2] > 1e-9
        if up.sum() < RISING_GROUP:
            continue
        _, sizes = np.unique(np.round(v[up], 9), axis=0, return_counts=True)
        group = int(sizes.max())
        if group >= max(RISING_GROUP, 0.005 * len(v)):
            largest = max(largest, group)
    return largest, len(frames)


def study_plan(run, scenario_arrest: float | None = None, base: Plan | None = None) -> Plan:
    """The plan of a study of ``run``: the quick plan's statistics (thresholds, windows, bootstrap), no
    arrest (or the scenario's), and a steady-flow window of 1.5 tau where the run is long enough (at
    least 3 snapshots, at most a quarter of the run)."""
    base = PLANS["quick"] if base is None else base
    times = np.asarray(run.times)
    dt = float(np.median(np.diff(times))) if len(times) > 1 else 1.0
    span = float(times[-1] - times[0]) if len(times) > 1 else 0.0
    window = min(max(base.steady_window, 3 * dt), max(span / 4.0, dt))
    arrest = scenario_arrest if scenario_arrest is not None and math.isfinite(scenario_arrest) else math.inf
    return replace(base, size="run", arrest_time=arrest, settle_after=0.0, steady_window=window,
                   series_widths=())


def parse_steady(spec: str | None) -> tuple[float, float] | None:
    """``--steady``: None or "auto" (detected), or T0:T1 in tau."""
    if spec is None or spec.strip() == "auto":
        return None
    a, sep, b = spec.partition(":")
    try:
        t0, t1 = float(a), float(b)
    except ValueError:
        raise InputError(f"--steady {spec!r}: expected auto or T0:T1 in tau, e.g. --steady 2:8") from None
    if not sep or not t1 > t0:
        raise InputError(f"--steady {spec!r}: expected T0:T1 with T1 after T0 (tau)")
    return t0, t1


def _open_folder(out: Path, run_path: Path) -> dict:
    """Check (or create) the study folder ``out`` of the run ``run_path``; returns its marker. A damaged
    marker is an :class:`InputError` naming it and the fix; a folder whose marker was removed is known
    again by its stages' manifests (the run they studied), and its marker is written anew."""
    marker = out / MARKER
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {out} is a file; give a folder for the study")
    if marker.is_file() or marker.is_symlink():
        record = _read_marker(out)
        if Path(record["run"]) != run_path:
            raise InputError(f"{out} holds the study of {record['run']}, not of {run_path}; choose another --out")
        return record
    studied = _studied_run(out)
    if studied is not None and Path(studied) != run_path:
        raise InputError(f"{out} holds the study of {studied} (its stages' records; {MARKER} is missing), not of "
                         f"{run_path}; choose another --out")
    if studied is None and out.is_dir() and any(out.iterdir()):
        raise InputError(f"--out {out} holds other files and no study; give a new or empty folder")
    if not out.parent.is_dir():
        raise MissingInputError(f"--out {out}: the folder {out.parent} does not exist; create it first")
    out.mkdir(exist_ok=True)
    record = {"run": str(run_path), "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
    write_atomically(marker, lambda tmp: tmp.write_text(json.dumps(record, indent=1)))
    return record


def _read_marker(out: Path) -> dict:
    """``out/study.json``, checked: a JSON object whose ``run`` is a path; else an :class:`InputError`
    naming the file and the fix."""
    marker = out / MARKER
    try:
        record = json.loads(marker.read_bytes().decode("utf-8"))
        problem = (None if isinstance(record, dict) and isinstance(record.get("run"), str) and record["run"] else
                   f"a JSON {type(record).__name__}, not an object" if not isinstance(record, dict) else
                   f"run {record.get('run')!r} is not the path of a run file")
    except (OSError, ValueError) as exc:  # UnicodeDecodeError is a ValueError
        problem = f"it cannot be read as JSON: {exc}"
    if problem:
        raise InputError(f"{marker} is damaged ({problem}); remove it (granel study then knows the folder by its "
                         "stages' records, and writes it again), or choose another --out")
    return record


def _studied_run(out: Path) -> str | None:
    """The run the stages in ``out`` studied, from their manifests' (or start markers') inputs; None where
    no stage records one."""
    if not out.is_dir():
        return None
    for name in ("measure", "tracers", "sizes", "analysis", "figures"):
        for record_name in ("stage.json", "stage.started"):
            try:
                record = json.loads((out / name / record_name).read_bytes().decode("utf-8", errors="replace"))
            except (OSError, ValueError):
                continue
            inputs = record.get("inputs") if isinstance(record, dict) else None
            run = inputs.get("run") if isinstance(inputs, dict) else None
            if isinstance(run, str) and run:
                return run
            subject = inputs.get("subject") if isinstance(inputs, dict) else None
            if isinstance(subject, dict) and isinstance(subject.get("run"), str) and subject["run"]:
                return subject["run"]
    return None


def _scenario_of(run):
    """The scenario granel simulated the run with, or None (an imported run)."""
    from ..model.scenario import Scenario

    stored = run.metadata.get("scenario") if hasattr(run, "metadata") else None
    return Scenario.from_dict(stored) if isinstance(stored, dict) else None


@dataclass
class _Run:
    """What the study reads of the run before its stages: the protocol (and why), the container, the
    moving boundary, the plan and the run's index."""

    protocol: FlowProtocol
    why: str
    container: Container | None
    stored_container: dict | None
    boundary: object
    plan: Plan
    index: str
    engine: str | None
    has_contacts: bool


def _read_run(run_path: Path, flow: str, given_steady, container, plan: Plan | None) -> _Run:
    """Open the run once: its flow protocol (:func:`flow_of`), its container, its moving boundary (where
    granel simulated it), the study's plan, and enough frames to detect a steady window."""
    from ..files.importers.container_of import resolve_container
    from ..files.runfile import load

    with load(run_path) as run:
        if len(run) < 2:
            raise InputError(f"{run_path}: {len(run)} frame(s); the study needs a run of several snapshots")
        scenario = _scenario_of(run)
        protocol, why = flow_of(run, flow, given_steady is not None, scenario)
        if isinstance(container, str):
            container = resolve_container(container, run)
        if container is not None:
            container.check(run[0], f"{run_path}, frame 0")
        boundary = scenario.flow_protocol().boundary(scenario) if scenario is not None else None
        plan = plan or study_plan(run, scenario.flow_protocol().arrest_at(scenario) if scenario is not None else None)
        times = np.asarray(run.times)
        dt = float(np.median(np.diff(times)))
        needed = rate_frames(times, plan) + 4  # the detection's shortest window (steady_of)
        if given_steady is None and len(run) < needed:
            raise InputError(f"{run_path}: {len(run)} frames ({times[0]:g} to {times[-1]:g} tau, every {dt:.3g} tau) are "
                             f"too few to detect a steady window, which needs {needed} (rates over "
                             f"{plan.steady_window:g} tau, then 4 frames more); give the window with --steady T0:T1, "
                             "or dump more snapshots")
        return _Run(protocol, why, container, run.metadata.get("container"), boundary, plan, run.index_digest(),
                    run.metadata.get("engine"), bool(np.any(np.asarray(run.contact_counts) > 0)))


def _notes(seen: _Run, given_steady) -> list[str]:
    """What the report says of how the run was read: the flow and why, the boundary, the window, the
    container, the tests a run without contacts cannot have, no arrest."""
    protocol, container, stored = seen.protocol, seen.container, seen.stored_container
    notes = [f"flow: {protocol.name}, {seen.why}"]
    if protocol.moving_boundary and seen.boundary is None:
        notes.append(f"{protocol.name}: the moving boundary ({protocol.moving_boundary}) is known only for runs granel "
                     "simulated; here no element is left out as that boundary")
    if given_steady is not None:
        notes.append(f"steady window given: t = {given_steady[0]:g} to {given_steady[1]:g} tau")
    if container is not None:
        notes.append(f"container {container} ({container.source}), applied to every frame")
    elif stored:
        notes.append(f"container {Container.from_dict(stored)} (stored in the run: {stored.get('source')})")
    if not seen.has_contacts:
        notes.append("the run has no contacts: only the kinematic tests (velocity gradient, |D0|, tracers, strain)")
    if not math.isfinite(seen.plan.arrest_time):
        notes.append("no arrest: tracers and the Lagrangian dilation from the run's first frame to its last")
    return notes


def study(run_path, out, *, flow: str = "auto", steady: str | None = None, container: str | Container | None = None,
          progress: bool = True, plan: Plan | None = None, label: str | None = None, threads: int | None = None) -> Path:
    """Run (or continue) the study's tests on the run file ``run_path`` into the folder ``out``; returns
    the report's path. ``flow``: :data:`FLOW_CHOICES`; ``steady``: None/"auto" or "T0:T1" (tau);
    ``container``: a :class:`Container`, its ``--container`` text, "infer", or None (the run's own);
    ``plan``: the statistics' plan (default :func:`study_plan`); ``threads``: the measurement's.
    The stages are :class:`~granel.study.pipeline.Pipeline`'s, as ``granel reproduce`` runs them, on the
    one flow read from the run file (no simulation)."""
    run_path = Path(run_path).resolve()
    if not run_path.is_file():
        raise MissingInputError(f"{run_path}: no such run file")
    out = Path(out)
    given_steady = parse_steady(steady)
    seen = _read_run(run_path, flow, given_steady, container, plan)
    protocol, container, stored = seen.protocol, seen.container, seen.stored_container
    notes = _notes(seen, given_steady)
    _open_folder(out, run_path)
    with FolderLock(out):
        reporter = Reporter(progress, 6)
        for line in notes:
            reporter.say(f"granel study: {line}")
        files = FlowFiles(run_path, protocol, given_steady, container)
        options = {"run": str(run_path), "index": seen.index, "flow": protocol.name, "steady": given_steady,
                   "container": None if container is None else container.to_dict()}
        subject = {"run": str(run_path), "engine": seen.engine, "flow": protocol.name, "flow_reason": seen.why,
                   "steady": "given" if given_steady is not None else "detected", "notes": notes,
                   "container": None if container is None else container.to_dict()} | (
                       {"stored_container": stored} if stored and container is None else {})
        studied = StudiedFlow(KEY, f"{label or run_path.stem} ({protocol.name})", None, files, run_inputs=options,
                              run_identity=seen.index, boundary=seen.boundary)
        done = Pipeline(out, seen.plan, reporter, threads=threads).run([studied], subject=subject)
        missing = missing_figures(done.figures.folder, done.figures.products)
        reused = sum(r.reused for r in done.results)
        reporter.say(f"granel study: wrote {done.report} ({reused} of {len(done.results)} stages reused"
                     + (f"; {len(missing)} figure{'s' if len(missing) > 1 else ''} with nothing to draw, not drawn: "
                        "the report says why" if missing else "") + ")")
        return done.report
