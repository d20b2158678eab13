"""``granel run``: simulate a preset or a scenario file on an engine, on one or several MPI ranks."""

from __future__ import annotations

import os
import sys
from pathlib import Path

from ..model.fills import FILL_PROTOCOLS
from ..errors import GranelError, InputError, OutputExistsError
from ..files.publish import refuse_inputs_as_outputs
from ..simulation.engines.mpi import launcher_rank, under_launcher

__all__ = ['add_run']


def add_run(sub):
    p = sub.add_parser(
        "run",
        help="simulate one of the study's flows (or a scenario TOML file) with LAMMPS and write a run file",
        description=(
            "Fill a container, settle it, then drain it through the slit, push it or shear it on a split "
            "bottom, with LAMMPS (or the native engine) and the "
            "contact model of the study, writing every snapshot (particles and contacts) to a run file. "
            "Long runs checkpoint; --resume continues an interrupted run."
        ),
        epilog="example: granel run tall-silo --size demo --out tall.h5",
    )
    from ..model.scenario import PRESETS  # noqa: PLC0415

    p.add_argument("scenario", help=f"a preset ({', '.join(PRESETS)}) or a scenario TOML file")
    p.add_argument("--size", choices=("demo", "quick", "paper"), default="demo", help="preset size (default demo)")
    p.add_argument("--engine", default="lammps", metavar="NAME",
                   help="simulation engine (default lammps; granel.simulation.engines.ENGINES lists them: "
                        + ", ".join(sorted(_engine_names())) + ")")
    p.add_argument("--np", type=int, default=1, metavar="N", help="MPI ranks: start the bundled mpiexec -n N (or launch granel run with your own mpirun/srun); default 1")
    p.add_argument("--threads", type=int, default=None, metavar="T",
                   help="; ".join(f"{s.name}: {s.threads_help}" for s in _engine_specs()))
    p.add_argument("--device", choices=_devices(), default="cpu",
                   help="where the engine runs (default cpu; "
                        + _devices_text() + ")")
    p.add_argument("--until", type=float, metavar="T", help="stop the flow at t = T tau (default: the scenario's flow_time)")
    p.add_argument("--seed", type=int, help="override the scenario's random seed")
    p.add_argument("--fill", choices=tuple(FILL_PROTOCOLS), default=None,
                   help="how the container is filled (default: the scenario's; every preset's is fast): fast (a "
                        "denser gas, settled on a coarser time step), rain (the protocol of earlier versions) or "
                        "pour (as the study); docs/reproduce.md compares them")
    p.add_argument("--settle-relax", choices=("fire", "quench"), default=None,
                   help="how the frictionless settling removes energy once the particles have landed (default: the "
                        "scenario's; every preset's is fire): fire (FIRE velocity mixing) or quench (velocities zeroed "
                        "every 2 tau, the protocol of earlier versions); docs/reproduce.md compares them")
    p.add_argument("--out", "-o", type=Path, required=True, help="run file to write (HDF5)")
    p.add_argument("--resume", action="store_true", help="continue an interrupted run from its last checkpoint")
    p.add_argument("--packing", type=Path, metavar="FILE",
                   help="start from a settled packing written by an earlier run (RUN.h5.packing) instead of filling")
    p.add_argument("--overwrite", action="store_true", help="replace --out if it exists")
    p.add_argument("--save-scenario", type=Path, metavar="TOML", help="also write the scenario as TOML (to edit and rerun)")
    p.add_argument("--quiet", "-q", action="store_true", help="no progress bars")
    p.set_defaults(func=_cmd_run)


def _engine_specs():
    from ..simulation.engines import ENGINES

    return [ENGINES[name] for name in sorted(ENGINES)]


def _engine_names():
    return [s.name for s in _engine_specs()]


def _devices_text():
    from ..simulation.engines import devices_text

    return devices_text()


def _devices():
    """Every device some registered engine runs on, cpu first."""
    return tuple(dict.fromkeys(d for s in _engine_specs() for d in s.devices))


def _scenario_from_args(args):
    from ..model.scenario import PRESETS, Scenario, preset

    if args.scenario in PRESETS:
        scenario = preset(args.scenario, args.size)
    elif Path(args.scenario).suffix.lower() == ".toml" or Path(args.scenario).exists():
        scenario = Scenario.load(args.scenario)
    else:
        raise InputError(f"{args.scenario!r} is neither a preset ({', '.join(PRESETS)}) nor a scenario TOML file")
    if args.seed is not None:
        scenario = scenario.replace(seed=args.seed)
    if args.fill is not None:
        scenario = scenario.replace(protocol__fill=args.fill)
    if args.settle_relax is not None:
        scenario = scenario.replace(protocol__settle_relax=args.settle_relax)
    return scenario


def _without_np(argv: list[str]) -> list[str]:
    """The command line without its --np option (the ranks that mpiexec starts run the rest)."""
    out, skip = [], False
    for arg in argv:
        if skip:
            skip = False
        elif arg == "--np":
            skip = True
        elif not arg.startswith("--np="):
            out.append(arg)
    return out


def _check_scenario_output(path: Path, overwrite: bool) -> None:
    """--save-scenario: an existing file only with --overwrite, and then only a scenario file."""
    from ..files.publish import check_output_file
    from ..model.scenario import Scenario

    def scenario_only(existing):
        try:
            Scenario.load(existing)
        except (GranelError, OSError, ValueError):
            raise OutputExistsError(f"--save-scenario {existing} exists and is not a granel scenario file; "
                                    "--overwrite replaces only scenario files, so choose another name") from None

    check_output_file(path, overwrite, "--save-scenario", scenario_only, "scenario.toml")


def _cmd_run(args) -> int:
    import subprocess

    from ..errors import EngineError
    from ..simulation.engines import engine_spec
    from ..model.scenario import PRESETS
    from ..simulation.driver import output_paths, simulate

    scenario = _scenario_from_args(args)
    scenario_file = None if args.scenario in PRESETS else Path(args.scenario)
    out_files = {"--save-scenario": args.save_scenario}
    if not args.resume:  # a resumed run reads its own files, then appends to them
        out_files.update(output_paths(args.out, filling=args.packing is None))
    # simulate() checks its own outputs against --packing; the scenario file and --save-scenario are the CLI's
    refuse_inputs_as_outputs(out_files, {"the scenario file": scenario_file,
                                         **({"--out": args.out} if args.resume else {})})
    # the scenario's TOML never goes over the packing it starts from, nor over any file of the run itself
    # (on --resume its checkpoint): those are never the scenario's to replace
    refuse_inputs_as_outputs({"--save-scenario": args.save_scenario},
                             {"--packing": args.packing, **output_paths(args.out, filling=True)})
    if args.save_scenario is not None:
        _check_scenario_output(args.save_scenario, args.overwrite)
    if args.np < 1:
        raise InputError(f"--np must be at least 1, got {args.np}")
    spec = engine_spec(args.engine)
    if not spec.mpi and (args.np > 1 or under_launcher()):
        raise InputError(f"engine {args.engine} runs in one process ({spec.threads_help} with --threads"
                         + (f", or --device {' or '.join(spec.devices[1:])}" if len(spec.devices) > 1 else "")
                         + "); drop --np and the MPI launcher")
    options = spec.options(threads=args.threads, device=args.device)
    if args.np > 1:
        if under_launcher():
            raise InputError("--np starts its own mpiexec, but this process was already started by an MPI launcher; "
                             "drop --np (the launcher's -n sets the ranks)")
        from ..simulation.engines.mpi import mpiexec_path

        cmd = [mpiexec_path(), "-n", str(args.np), sys.executable, "-m", "granel.cli", *_without_np(args.argv)]
        result = subprocess.run(cmd, env={**os.environ, "OMP_NUM_THREADS": str(1 if args.threads is None else args.threads)})
        if result.returncode == 2:  # granel's own error, already printed by rank 0
            return 2
        if result.returncode != 0:
            raise EngineError(f"the run on {args.np} MPI ranks failed (exit status {result.returncode}); "
                              "its messages are above")
        _print_steady_line(args.out, scenario)  # here, not on rank 0: mpiexec may end it once the others exit
        return 0
    root = launcher_rank() == 0
    if args.save_scenario is not None and root:
        from ..files.publish import write_new

        write_new(args.save_scenario, scenario.save, args.overwrite)
    engine = spec.factory(**options)
    summary = simulate(scenario, engine, args.out, until=args.until, resume=args.resume, overwrite=args.overwrite,
                       packing=args.packing, progress=not args.quiet)
    if not engine.is_root:
        return 0
    ranks = summary.engine.get("mpi_ranks", 1)
    rate = f"; {summary.particle_steps_per_second:.3g} particle-steps/s in the flow" if summary.particle_steps_per_second else ""
    print(f"{summary.fill}{rate}" + (f" on {ranks} MPI ranks" if ranks > 1 else ""))
    from ..files.runfile import load

    with load(args.out) as run:
        print(f"wrote {args.out}: {len(run)} frames, t = {run.times[0]:.2f} to {run.times[-1]:.2f} tau"
              + (f"; {summary.deleted} particles left through the slit" if summary.deleted else ""))
    if not under_launcher():
        _print_steady_line(args.out, scenario)
    return 0


def _print_steady_line(out, scenario) -> None:
    from ..files.runfile import load

    with load(out) as run:
        line = steady_line(run, scenario)
    if line:
        print(line, flush=True)


#: most particles a run's first frame may hold for ``granel run`` to read every frame's velocities for its
#: steady-state line at the end (a cumulative signal, the discharge, reads only the file's index)
STEADY_LINE_PARTICLES = 20_000


def steady_line(run, scenario) -> str:
    """When the flow of ``run`` was steady by its protocol's signal (:mod:`granel.statistics.steady`: the
    discharge rate or the mean speed within 10 % over windows of 5 frames), as a line; "" for a run too
    large to read again here (granel study finds it)."""
    import numpy as np

    from ..statistics.steady import REST_SPEED, at_rest, last_share, steady_window

    signal = scenario.flow_protocol().steady_signal
    if not signal.cumulative and len(run) and len(run[0]) > STEADY_LINE_PARTICLES:
        return ""
    times, values = signal(run)
    flowing = np.asarray(times) >= 0
    times, values = np.asarray(times)[flowing], np.asarray(values)[flowing]
    if not signal.cumulative and len(values) and at_rest(times, values):
        return (f"the flow has stopped: the {signal.quantity} over its last tenth is "
                f"{float(np.mean(values[last_share(times)])):.2g}, below {REST_SPEED:g}")
    window = steady_window(times, values, cumulative=signal.cumulative)
    if window is None:
        return (f"no steady window in the {signal.quantity} (within 10 % over 5-frame windows): the flow may not "
                "have reached one; a longer protocol.flow_time may")
    return f"the {signal.quantity}: {window}"
