"""Small builders for the tests: synthetic frames, the bundled run as the study's flows, child processes."""

import contextlib

import numpy as np
import pytest

import granel


def make_frame(x, v=None, box=None, radius=0.5, mass=1.0, contacts=None, time=0.0):
    x = np.asarray(x, dtype=float)
    n = len(x)
    if box is None:
        box = granel.Box([-50, -50, -50], [50, 50, 50], (False, False, False))
    v = np.zeros((n, 3)) if v is None else v
    return granel.Frame(time, np.arange(n), x, v, np.zeros((n, 3)), np.broadcast_to(radius, (n,)), np.broadcast_to(mass, (n,)), box, contacts)


def net_contact_force(frame):
    """Sum over each particle's contacts (walls included) of the force on it, (n, 3)."""
    c = frame.contacts
    force = np.zeros((len(frame), 3))
    np.add.at(force, c.i, c.force)
    pp = ~c.is_wall
    np.add.at(force, c.j[pp], -c.force[pp])
    return force


def random_rotation(rng):
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] = -q[:, 0]
    return q


def skip_without_lammps():
    """Skip the calling test module, with the reason, when the LAMMPS wheel cannot be used here."""
    from granel.simulation.engines.lammps_library import import_lammps

    try:
        import_lammps()
    except ImportError as exc:  # pragma: no cover - depends on the environment
        pytest.skip(f"LAMMPS is not usable here ({exc})", allow_module_level=True)


def sigint_as_default():
    """``preexec_fn`` for a child a test interrupts with SIGINT: its disposition back to the default. A
    shell without job control starts background commands with SIGINT ignored (``nohup ... &``), the child
    inherits that, and Python then installs no KeyboardInterrupt handler: the signal would do nothing."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_DFL)


#: the statistics' plan the study's tests use on the bundled push run (11 frames: short windows)
BUNDLED_PUSH_PLAN = dict(arrest_time=1.8, settle_after=0.2, n_boot=60, windows=(1, 2, 5), coaxiality_threshold=0.01,
                         steady_window=0.6, steady_tolerance=0.3)


@contextlib.contextmanager
def bundled_push_flows():
    """The bundled push run measured on the study's cells and boxes and tracked on a 5d lattice, as the
    study's ``FlowData`` (key ``push``) with the demo plan of :data:`BUNDLED_PUSH_PLAN`; yields (flows,
    plan) and closes the run after."""
    from importlib import resources

    from granel.lagrangian.tracers import Tracers
    from granel.measurement import CellGrid
    from granel.study.plans import Plan
    from granel.study.products import FlowData

    with resources.as_file(resources.files("granel") / "data" / "example-push.h5") as path:
        run = granel.load(path)
        try:
            cells, boxes = granel.Measurement(CellGrid.for_box(run[0].box), blocks=(None, (2, 1, 2))).run(run)
            history = Tracers(spacing=5.0).compute(run, cells).history
            flows = {"push": FlowData("push", "wide silo pushing", 25.0, run, cells, boxes, history)}
            yield flows, Plan("demo", **BUNDLED_PUSH_PLAN)
        finally:
            run.close()
