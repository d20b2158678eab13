"""The `granel` command line. Thin: parses arguments and calls the public API."""

from __future__ import annotations

import argparse
import os
import sys
import warnings
from pathlib import Path

from .errors import InputError, MissingInputError, OutputExistsError
from .files.publish import refuse_inputs_as_outputs

__all__ = ["main"]


def _add_run(sub):
    p = sub.add_parser(
        "run",
        help="simulate one of the study's flows (or a scenario TOML file) with LAMMPS and write a run file",
        description=(
            "Fill a container, settle it, then drain it through the slit or push it, with LAMMPS and the "
            "contact model of the study, writing every snapshot (particles and contacts) to a run file. "
            "Long runs checkpoint; --resume continues an interrupted run."
        ),
        epilog="example: granel run tall-silo --size demo --out tall.h5",
    )
    p.add_argument("scenario", help="a preset (tall-silo, wide-silo, wide-push) or a scenario TOML file")
    p.add_argument("--size", choices=("demo", "quick", "paper"), default="demo", help="preset size (default demo)")
    p.add_argument("--engine", default="lammps", metavar="NAME",
                   help="simulation engine (default lammps; granel.simulation.engines.ENGINES lists them: "
                        + ", ".join(sorted(_engine_names())) + ")")
    p.add_argument("--np", type=int, default=1, metavar="N", help="MPI ranks: start the bundled mpiexec -n N (or launch granel run with your own mpirun/srun); default 1")
    p.add_argument("--threads", type=int, default=None, metavar="T",
                   help="; ".join(f"{s.name}: {s.threads_help}" for s in _engine_specs()))
    p.add_argument("--device", choices=_devices(), default="cpu",
                   help="where the engine runs (default cpu; "
                        + "; ".join(f"{s.name}: {', '.join(s.devices)}" for s in _engine_specs()) + ")")
    p.add_argument("--until", type=float, metavar="T", help="stop the flow at t = T tau (default: the scenario's flow_time)")
    p.add_argument("--seed", type=int, help="override the scenario's random seed")
    p.add_argument("--fill", choices=("rain", "fast", "pour"), default=None,
                   help="how the container is filled (default: the scenario's; every preset's is fast): fast (a "
                        "denser gas, settled on a coarser time step), rain (the protocol of earlier versions) or "
                        "pour (as the study); docs/reproduce.md compares them")
    p.add_argument("--out", "-o", type=Path, required=True, help="run file to write (HDF5)")
    p.add_argument("--resume", action="store_true", help="continue an interrupted run from its last checkpoint")
    p.add_argument("--packing", type=Path, metavar="FILE",
                   help="start from a settled packing written by an earlier run (RUN.h5.packing) instead of filling")
    p.add_argument("--overwrite", action="store_true", help="replace --out if it exists")
    p.add_argument("--save-scenario", type=Path, metavar="TOML", help="also write the scenario as TOML (to edit and rerun)")
    p.add_argument("--quiet", "-q", action="store_true", help="no progress bars")
    p.set_defaults(func=_cmd_run)


def _engine_specs():
    from .simulation.engines import ENGINES

    return [ENGINES[name] for name in sorted(ENGINES)]


def _engine_names():
    return [s.name for s in _engine_specs()]


def _devices():
    """Every device some registered engine runs on, cpu first."""
    return tuple(dict.fromkeys(d for s in _engine_specs() for d in s.devices))


def _scenario_from_args(args):
    from .model.scenario import PRESETS, Scenario, preset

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
    return scenario


#: rank variables that MPI launchers set for the processes they start (MPICH/Hydra, Open MPI, PMIx, MVAPICH)
_MPI_RANK_VARIABLES = ("PMI_RANK", "OMPI_COMM_WORLD_RANK", "PMIX_RANK", "MV2_COMM_WORLD_RANK")
#: Slurm's task number, also set in a batch script outside srun (so it does not mean "under a launcher")
_SLURM_RANK_VARIABLE = "SLURM_PROCID"


def launcher_rank() -> int:
    """This process's MPI rank as the launcher (mpiexec, mpirun, srun) announced it; 0 outside MPI."""
    for name in (*_MPI_RANK_VARIABLES, _SLURM_RANK_VARIABLE):
        value = os.environ.get(name)
        if value is not None and value.strip().isdigit():
            return int(value)
    return 0


def under_launcher() -> bool:
    return any(os.environ.get(name) is not None for name in _MPI_RANK_VARIABLES)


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


def _cmd_run(args) -> int:
    import subprocess

    from .errors import EngineError
    from .simulation.engines import engine_spec
    from .model.scenario import PRESETS
    from .simulation.driver import output_paths, simulate

    scenario = _scenario_from_args(args)
    scenario_file = None if args.scenario in PRESETS else Path(args.scenario)
    out_files = {"--save-scenario": args.save_scenario}
    if not args.resume:  # a resumed run reads its own files, then appends to them
        out_files.update(output_paths(args.out, filling=args.packing is None))
    # simulate() checks its own outputs against --packing; the scenario file and --save-scenario are the CLI's
    refuse_inputs_as_outputs(out_files, {"the scenario file": scenario_file,
                                         **({"--out": args.out} if args.resume else {})})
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
        from .simulation.engines.mpi import mpiexec_path

        cmd = [mpiexec_path(), "-n", str(args.np), sys.executable, "-m", "granel.cli", *_without_np(args.argv)]
        result = subprocess.run(cmd, env={**os.environ, "OMP_NUM_THREADS": str(1 if args.threads is None else args.threads)})
        if result.returncode == 2:  # granel's own error, already printed by rank 0
            return 2
        if result.returncode != 0:
            raise EngineError(f"the run on {args.np} MPI ranks failed (exit status {result.returncode}); "
                              "its messages are above")
        return 0
    root = launcher_rank() == 0
    if args.save_scenario is not None and root:
        scenario.save(args.save_scenario)
    engine = spec.factory(**options)
    summary = simulate(scenario, engine, args.out, until=args.until, resume=args.resume, overwrite=args.overwrite,
                       packing=args.packing, progress=not args.quiet)
    if not engine.is_root:
        return 0
    ranks = summary.engine.get("mpi_ranks", 1)
    rate = f"; {summary.particle_steps_per_second:.3g} particle-steps/s in the flow" if summary.particle_steps_per_second else ""
    print(f"{summary.fill}{rate}" + (f" on {ranks} MPI ranks" if ranks > 1 else ""))
    from .files.runfile import load

    with load(args.out) as run:
        print(f"wrote {args.out}: {len(run)} frames, t = {run.times[0]:.2f} to {run.times[-1]:.2f} tau"
              + (f"; {summary.deleted} particles left through the slit" if summary.deleted else ""))
    return 0


def _add_measure(sub):
    p = sub.add_parser(
        "measure",
        help="measure granular elements (phi, stress, mu, velocity gradient, I0, ...) on every frame of a run",
        description=(
            "Measure the granular elements of a run on a grid of cells and write the fields, one record per "
            "frame (or per time window), to a netCDF file with units and descriptions in its attributes."
        ),
        epilog="example: granel measure run.h5 --out fields.nc --window 20 --plot fields.png",
    )
    p.add_argument("run", type=Path, help="run file (HDF5, written by granel)")
    p.add_argument("--out", "-o", type=Path, required=True, help="fields file to write (netCDF-4, .nc)")
    p.add_argument("--cell", nargs=3, type=float, metavar=("DX", "DY", "DZ"), default=(2.5, 8.0, 2.5),
                   help="cell size in d (default 2.5 8 2.5; along the periodic y axis the cell is fitted to the period)")
    p.add_argument("--block", nargs=3, type=int, metavar=("BX", "BY", "BZ"),
                   help="measure larger elements of BX x BY x BZ cells, e.g. 2 1 2 for the study's 5d x 8d x 5d boxes")
    p.add_argument("--block-stride", nargs=3, type=int, metavar=("SX", "SY", "SZ"),
                   help="step between blocks in cells (default: the block size; 1 1 1 for overlapping blocks)")
    p.add_argument("--window", type=int, default=1, metavar="N",
                   help="average N consecutive frames (tensors first, derived fields after); default 1")
    p.add_argument("--window-stride", type=int, metavar="S", help="start a new window every S frames (default N)")
    p.add_argument("--frames", metavar="SEL", help="frames to measure: START:STOP[:STEP] or a list 0,5,9 (default all); "
                        "write a selection that starts with '-' as --frames=-10:")
    p.add_argument("--min-particles", type=int, default=4, help="fewest particles for a velocity-gradient fit (default 4)")
    p.add_argument("--plot", type=Path, metavar="PNG", help="also draw maps of phi, p, mu and |D0| of the last record")
    p.add_argument("--workers", type=int, default=1, metavar="N",
                   help="measure frames in N processes (results identical to one process); default 1")
    p.add_argument("--threads", type=int, metavar="T",
                   help="threads per process for the per-cell sums (results identical for any T); "
                        "default: the cores this process may use, shared out among the --workers (1 per task "
                        "with --scheduler)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="measure on a Dask cluster: the scheduler's address, e.g. tcp://host:8786 (needs "
                        "pip install 'granel[dask]'; every worker must see the run file at the same path)")
    p.add_argument("--overwrite", action="store_true", help="replace --out if it exists")
    p.add_argument("--quiet", "-q", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_measure)


def _cmd_measure(args) -> int:
    from .files.fields import FieldsWriter
    from .plotting import field_maps
    from .measurement.run import measure_run, parse_frames, window_groups
    from .files.fields import provenance
    from .files.runfile import load

    if args.plot is not None and args.plot.suffix.lower() != ".png":
        raise InputError(f"--plot {args.plot}: the figure is written as PNG; give a name ending in .png")
    if args.workers < 1:
        raise InputError(f"--workers must be at least 1, got {args.workers}")
    if args.threads is not None and args.threads < 1:
        raise InputError(f"--threads must be at least 1, got {args.threads}")
    if args.scheduler is not None and args.workers > 1:
        raise InputError("--scheduler measures on a Dask cluster and --workers in local processes: give one of them")
    if args.block_stride is not None and args.block is None:
        raise InputError("--block-stride steps between blocks, so it needs --block BX BY BZ (the block size in cells)")
    refuse_inputs_as_outputs({"--out": args.out, "--plot": args.plot}, {"the run file": args.run})
    run = load(args.run)
    frames = parse_frames(args.frames, len(run))
    groups = window_groups(frames, args.window, args.window_stride)
    if not groups:
        raise InputError(
            f"the selection holds {len(frames)} frames, fewer than one window of {args.window}; nothing written"
        )
    measured = sorted({k for group in groups for k in group})
    attrs = {
        **provenance(run, measured),
        "cell": list(args.cell),
        "block": list(args.block) if args.block else "",
        "block_stride": list(args.block_stride) if args.block_stride else "",
        "window": args.window,
        "window_stride": args.window_stride or args.window,
        "min_particles": args.min_particles,
    }
    last = None
    with FieldsWriter(args.out, attrs=attrs, overwrite=args.overwrite) as writer:  # refuses an existing --out
        for ds in measure_run(
            run, cell=tuple(args.cell), frames=frames, window=args.window, window_stride=args.window_stride,
            progress=not args.quiet, workers=args.workers, block=args.block, block_stride=args.block_stride,
            min_particles=args.min_particles, threads=args.threads, scheduler=args.scheduler,
        ):
            writer.append(ds)
            last = ds
    print(f"wrote {writer.n_records} records on a {dict(last.sizes)} grid to {args.out}")
    if args.plot is not None:
        field_maps(last, args.plot)
        print(f"wrote maps of the last record (t = {last.attrs['time']:.2f} tau) to {args.plot}")
    return 0


def _add_tracers(sub):
    p = sub.add_parser(
        "tracers",
        help="follow Lagrangian granular elements: positions, fields (phi, mu, p, |D0|, I0) and Hencky strain",
        description=(
            "Seed tracers on a lattice in x-z, advect them with the measured mean velocity v0, sample the measured "
            "fields along them, and fit the deformation gradient of the particles labelled around each at the "
            "start (polar decomposition, Hencky strain). Writes a netCDF file with dims tracer, time, i, j."
        ),
        epilog="example: granel tracers run.h5 --fields fields.nc --out tracers.nc",
    )
    p.add_argument("run", type=Path, help="run file (HDF5)")
    p.add_argument("--fields", type=Path, required=True, help="fields file of the same run (granel measure, no --window)")
    p.add_argument("--out", "-o", type=Path, required=True, help="tracer histories to write (netCDF)")
    p.add_argument("--spacing", type=float, default=5.0, help="seed lattice spacing in x and z, d (default 5)")
    p.add_argument("--start", type=int, default=0, help="record where tracers start and particles are labelled (default 0)")
    p.add_argument("--window", type=int, default=1, help="average the sampled fields over N snapshots (default 1)")
    p.add_argument("--min-particles", type=int, default=8, help="an element ends with fewer labelled particles (default 8)")
    p.add_argument("--overwrite", action="store_true", help="replace --out if it exists")
    p.add_argument("--quiet", "-q", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_tracers)


def _cmd_tracers(args) -> int:
    from .files.fields import check_replaceable_netcdf, load_fields
    from .files.publish import publish, temporary_beside
    from .files.runfile import load
    from .lagrangian.tracers import Tracers

    refuse_inputs_as_outputs({"--out": args.out}, {"the run file": args.run, "--fields": args.fields})
    if args.out.exists() and not args.overwrite:
        raise OutputExistsError(f"{args.out} exists; choose another --out or pass --overwrite")
    check_replaceable_netcdf(args.out, "granel tracers")
    if args.out.is_dir():
        raise InputError(f"--out {args.out} is a directory; give a file name (e.g. {args.out}/tracers.nc)")
    if not args.out.parent.is_dir():
        raise MissingInputError(f"--out {args.out}: the folder {args.out.parent} does not exist; create it first")
    tracers = Tracers(spacing=args.spacing, start=args.start, min_particles=args.min_particles, window=args.window)
    with load(args.run) as run:
        fields = load_fields(args.fields)
        history = tracers.compute(run, fields, progress=not args.quiet).history
    history.attrs.update(run_file=os.path.abspath(args.run), fields_file=os.path.abspath(args.fields))
    part = temporary_beside(args.out)
    try:
        history.to_netcdf(part)
        publish(part, args.out, args.overwrite)
    except BaseException:
        if part.exists():
            part.unlink()
        raise
    alive = history.alive.values.astype(bool)
    print(f"wrote {args.out}: {history.sizes['tracer']} tracers over {history.sizes['time']} snapshots; "
          f"{int(alive[:, -1].sum())} still inside the flow at the end")
    return 0


def _add_plot(sub):
    p = sub.add_parser("plot", help="draw maps of measured fields from a fields file as a PNG",
                       description="Draw x-z maps of measured fields (averaged over y) at one time of a fields file.")
    p.add_argument("fields", type=Path, help="fields file written by `granel measure`")
    p.add_argument("--out", "-o", type=Path, required=True, help="PNG file to write")
    p.add_argument("--time-index", type=int, default=-1, help="which record (default -1, the last)")
    p.add_argument("--vars", nargs="+", default=["phi", "p", "mu", "D0_norm"], help="variables to map")
    p.set_defaults(func=_cmd_plot)


def _cmd_plot(args) -> int:
    from .files.fields import load_fields
    from .plotting import field_maps

    refuse_inputs_as_outputs({"--out": args.out}, {"the fields file": args.fields})
    if args.out.suffix.lower() != ".png":
        raise InputError(f"--out {args.out}: the figure is written as PNG; give a name ending in .png")
    ds = load_fields(args.fields)
    missing = [name for name in args.vars if name not in ds]
    if missing:
        raise InputError(f"--vars: {', '.join(missing)} not in {args.fields}; it holds {', '.join(ds.data_vars)}")
    n = ds.sizes["time"]
    if not -n <= args.time_index < n:
        raise InputError(f"--time-index {args.time_index} is outside the file's {n} records")
    rec = ds.isel(time=args.time_index)
    rec.attrs["time"] = float(rec.time)
    field_maps(rec, args.out, variables=args.vars)
    print(f"wrote {args.out}")
    return 0


def _add_example(sub):
    p = sub.add_parser("example", help="write the bundled example run (a small pushing flow simulated with LAMMPS)",
                       description="Copy granel's bundled example run file, to try `granel measure` on real DEM data.")
    p.add_argument("out", type=Path, help="where to write the run file (.h5)")
    p.add_argument("--overwrite", action="store_true", help="replace OUT if it exists")
    p.set_defaults(func=_cmd_example)


def _cmd_example(args) -> int:
    import shutil
    from importlib import resources

    if args.out.exists() and not args.overwrite:
        raise OutputExistsError(f"{args.out} exists; choose another name or pass --overwrite")
    src = resources.files("granel") / "data" / "example-push.h5"
    with resources.as_file(src) as path:
        shutil.copyfile(path, args.out)
    from .files.runfile import load

    with load(args.out) as run:
        print(f"wrote {args.out}: {len(run)} frames, t = {run.times[0]:.2f} to {run.times[-1]:.2f} tau, "
              f"{len(run[0])} particles in the first frame")
    return 0


def _add_check(sub):
    p = sub.add_parser("check", help="read every frame of a run file and report damage; --salvage copies what can be read",
                       description=("Read every frame of a run file, verifying its checksums, and say which frames can "
                                    "be read. Exit status 0 for an intact run, 1 for a damaged one. With --salvage, "
                                    "copy the readable frames into a new run file."),
                       epilog="example: granel check run.h5 --salvage run-salvaged.h5")
    p.add_argument("run", type=Path, help="run file (HDF5)")
    p.add_argument("--salvage", type=Path, metavar="NEW.h5", help="write the readable frames to this new run file")
    p.add_argument("--overwrite", action="store_true", help="replace --salvage if it exists")
    p.add_argument("--quiet", "-q", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_check)


def _cmd_check(args) -> int:
    from .files.check import check_run, salvage_run

    if args.salvage is not None:
        report = salvage_run(args.run, args.salvage, overwrite=args.overwrite, progress=not args.quiet)
        print(report)
        print(f"wrote {args.salvage}: the {len(report.readable)} readable frames")
        return 0
    report = check_run(args.run, progress=not args.quiet)
    print(report)
    return 0 if report.intact else 1


def _add_import(sub):
    p = sub.add_parser(
        "import",
        help="import another program's DEM output (LAMMPS or LIGGGHTS dumps) into a run file that measure and tracers take",
        description=(
            "Read LAMMPS or LIGGGHTS dumps into a run file. Particles: dump custom files (plain or .gz; columns "
            "by their header names). LAMMPS contacts: dump local files of compute property/local patom1 patom2 "
            "with compute pair/local p1 p2 p3 fx fy fz of a granular pair style, and the contacts columns of "
            "wall/gran fixes (f_ID[1..8], in the particle dump or in --walls dumps). LIGGGHTS contacts: dump "
            "local files of compute pair/gran/local (--pairs) and of compute wall/gran/local (--walls, once "
            "per wall compute). Snapshots are matched by timestep. docs/import.md."
        ),
        epilog=("examples: granel import lammps --particles 'part.*.dump.gz' --pairs pair.dump "
                "--columns patom1=c_ids[1] patom2=c_ids[2] p1=c_pl[1] p2=c_pl[2] p3=c_pl[3] fx=c_pl[4] fy=c_pl[5] "
                "fz=c_pl[6] --dt 1e-4 --out run.h5;  granel import liggghts --particles 'post/part*.dump' "
                "--pairs 'post/pair*.dump' --pair-keywords 'pos id force delta' --walls 'post/wall*.dump' "
                "--wall-keywords 'pos id force delta' --dt 1e-5 --out run.h5"),
    )
    p.add_argument("source", choices=("lammps", "liggghts"), help="the program that wrote the files")
    p.add_argument("--particles", required=True, nargs="+", metavar="FILES",
                   help="dump custom files: paths or glob patterns (quote them)")
    p.add_argument("--pairs", nargs="+", metavar="FILES", help="dump local files of the particle contacts")
    p.add_argument("--walls", nargs="+", action="append", metavar="FILES",
                   help="lammps: per-atom dumps of wall fixes' contacts columns; liggghts: dump local files of one "
                        "compute wall/gran/local (give --walls again for each further wall compute)")
    p.add_argument("--out", "-o", type=Path, required=True, help="the run file to write (HDF5)")
    p.add_argument("--columns", nargs="+", default=[], metavar="NAME=COLUMN",
                   help="which dump column holds a quantity granel reads (id x y z radius diameter mass density vx "
                        "vy vz omegax omegay omegaz; lammps also patom1 patom2 p1 p2 p3 fx fy fz)")
    p.add_argument("--pair-keywords", metavar="'KW ...'",
                   help="liggghts: the keywords compute pair/gran/local was defined with (default: none, i.e. "
                        "LIGGGHTS's default pos vel id force torque history contactArea)")
    p.add_argument("--wall-keywords", metavar="'KW ...'",
                   help="liggghts: the keywords of compute wall/gran/local (default: LIGGGHTS's default)")
    p.add_argument("--history-width", type=int, metavar="N",
                   help="liggghts: history columns of the pair compute, when the dump leaves out its last columns "
                        "(default: found from the highest column c_ID[k] in the dump)")
    p.add_argument("--wall-history-width", type=int, metavar="N",
                   help="liggghts: the same for the wall computes")
    p.add_argument("--compute", metavar="ID", help="liggghts: the pair compute's ID, if the contact dump holds several")
    p.add_argument("--dt", type=float, help="time step, turning timesteps into times (when the dumps have no ITEM: TIME; "
                                            "LIGGGHTS's never have)")
    p.add_argument("--skip-bad", action="store_true", help="skip bad snapshots (and damaged files) and list them at the end")
    p.add_argument("--precision", choices=("mixed", "double"), default="mixed", help="run-file precision (default mixed)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing run file")
    p.add_argument("--quiet", "-q", action="store_true", help="no progress")
    p.set_defaults(func=_cmd_import)


def _cmd_import(args) -> int:
    from .files.importers import import_run
    from .files.importers.lammps import expand

    columns = {}
    for item in args.columns:
        name, sep, column = item.partition("=")
        if not sep or not name or not column:
            raise InputError(f"--columns {item}: expected NAME=COLUMN, e.g. patom1=c_ids[1]")
        columns[name] = column
    if args.dt is not None and not args.dt > 0:
        raise InputError(f"--dt must be a positive time step, got {args.dt}")
    liggghts = {name: value for name, value in (
        ("pair_keywords", args.pair_keywords), ("wall_keywords", args.wall_keywords),
        ("history_width", args.history_width), ("wall_history_width", args.wall_history_width),
        ("compute", args.compute)) if value is not None}
    if liggghts and args.source != "liggghts":
        options = ", ".join("--" + name.replace("_", "-") for name in liggghts)
        raise InputError(f"{options}: options of LIGGGHTS's contact computes; LAMMPS contacts are mapped with --columns")
    for option, width in (("--history-width", args.history_width), ("--wall-history-width", args.wall_history_width)):
        if width is not None and width < 0:
            raise InputError(f"{option} must be 0 or more columns, got {width}")
    wall_groups = args.walls or []
    walls = (wall_groups if args.source == "liggghts" else [f for group in wall_groups for f in group]) or None
    inputs = {}
    for option, spec in (("--particles", args.particles), ("--pairs", args.pairs),
                         ("--walls", [f for group in wall_groups for f in group])):
        if spec:
            for k, path in enumerate(expand(spec)):
                inputs[f"{option} file {k + 1}"] = path
    refuse_inputs_as_outputs({"--out": args.out}, inputs)
    summary = import_run(args.out, args.particles, args.pairs, walls, columns=columns, dt=args.dt,
                         skip_bad=args.skip_bad, overwrite=args.overwrite, precision=args.precision,
                         progress=not args.quiet, source=args.source, liggghts=liggghts or None)
    lo, hi = summary.particles
    print(f"wrote {args.out}: {summary.frames} frames of {lo}{'' if lo == hi else f' to {hi}'} particles")
    if summary.skipped:
        print(f"skipped {len(summary.skipped)} bad snapshot(s):")
        for message in summary.skipped:
            print(f"  {message}")
    return 0


def _add_export(sub):
    p = sub.add_parser("export", help="write fields (and tracers) as VTK files for ParaView, or particles for OVITO",
                       description="Write a fields file as a time series of VTK rectilinear grids (.vtr, cell data "
                                   "with granel's names; tensors as 9 components) with a .pvd collection, and "
                                   "tracers as .vtp polylines. docs/export.md.",
                       epilog="examples: granel export vtk fields.nc --tracers tracers.nc --out paraview/; "
                              "granel export particles run.h5 --fields fields.nc --out particles.dump")
    p.add_argument("format", choices=("vtk", "particles"),
                   help="vtk: fields (and tracers) for ParaView; particles: a LAMMPS dump for OVITO whose particles "
                        "carry their cell's fields and their own stress (then SOURCE is the run file and --fields "
                        "is needed)")
    p.add_argument("source", type=Path, help="vtk: the fields file; particles: the run file")
    p.add_argument("--fields", type=Path, help="particles: the fields file measured on the run")
    p.add_argument("--tracers", type=Path, help="vtk: tracers file (written by granel tracers)")
    p.add_argument("--out", "-o", type=Path, required=True, help="vtk: folder for the files (created); particles: the dump")
    p.set_defaults(func=_cmd_export)


def _cmd_export(args) -> int:
    from .files.exporters import fields_to_vtk, particles_dump

    if args.format == "particles":
        if args.fields is None:
            raise InputError("export particles needs --fields FIELDS.nc (the fields measured on the run)")
        if args.tracers is not None:
            raise InputError("--tracers is for export vtk")
        refuse_inputs_as_outputs({"--out": args.out}, {"the run file": args.source, "--fields": args.fields})
        n = particles_dump(args.source, args.fields, args.out)
        print(f"wrote {n} snapshots to {args.out} (open it in OVITO)")
        return 0
    if args.out.exists() and not args.out.is_dir():
        raise InputError(f"--out {args.out}: not a folder; the export writes several files into a folder")
    refuse_inputs_as_outputs({"--out": args.out}, {"the fields file": args.source, "--tracers": args.tracers})
    files = fields_to_vtk(args.source, args.out, tracers=args.tracers)
    print(f"wrote {len(files)} files to {args.out} (open {args.out / 'fields.pvd'} in ParaView)")
    return 0


def build_parser() -> argparse.ArgumentParser:
    from . import __version__

    parser = argparse.ArgumentParser(
        prog="granel",
        description=(
            "granel: granular elements from DEM simulations of dense granular flow. Measures packing fraction, "
            "contact stress, Mohr-Coulomb mu, velocity gradient and I0 on a grid of cells (Rycroft, Kamrin & "
            "Bazant 2009). Units: particle diameter d, particle mass m, gravity g, tau = sqrt(d/g)."
        ),
    )
    parser.add_argument("--version", action="version", version=f"granel {__version__}")
    sub = parser.add_subparsers(title="commands", metavar="COMMAND")
    _add_example(sub)
    _add_run(sub)
    _add_measure(sub)
    _add_tracers(sub)
    _add_plot(sub)
    _add_check(sub)
    _add_import(sub)
    _add_export(sub)
    _add_registered_commands(sub)
    return parser


#: the entry-point group through which a package adds commands to ``granel``: each entry point is a
#: function that takes argparse's subparsers and adds its own (the study registers ``reproduce`` and
#: ``figures`` here, in pyproject.toml, so that nothing in the library imports the study)
COMMAND_GROUP = "granel.commands"


def _add_registered_commands(sub):
    from importlib.metadata import entry_points

    for ep in sorted(entry_points(group=COMMAND_GROUP), key=lambda e: e.name):
        ep.load()(sub)


def main(argv=None) -> int:
    from .errors import GranelError

    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    args = parser.parse_args(argv)
    if not hasattr(args, "func"):
        parser.print_help()
        return 2
    args.argv = argv
    try:
        with warnings.catch_warnings():
            warnings.showwarning = _show_warning
            return args.func(args)
    except GranelError as exc:
        return _fail(f"granel: error: {exc}", 2)
    except KeyboardInterrupt:
        return _fail("granel: interrupted (files already complete are intact; a run continues with --resume)", 130)
    except OSError as exc:
        if exc.errno is None:  # not the operating system's (an HDF5 or netCDF library message): a bug to report
            return _internal_error(exc)
        where = f"{exc.filename}: " if exc.filename else ""
        return _fail(f"granel: error: {where}{exc.strerror or exc} (check the path, its permissions and the free "
                     "space of its disk)", 2)
    except MemoryError:
        return _fail("granel: error: out of memory; measure fewer frames at a time, or use larger cells", 2)
    except Exception as exc:  # noqa: BLE001 - the last line of defence between a bug and the user
        return _internal_error(exc)


#: set to see the traceback of an internal error
DEBUG_VARIABLE = "GRANEL_DEBUG"


def _show_warning(message, category, filename, lineno, file=None, line=None):
    """Warnings reach the user as one line each, like errors (no source line)."""
    if launcher_rank() == 0:
        print(f"granel: warning: {message}", file=sys.stderr)


def _fail(message: str, status: int) -> int:
    if launcher_rank() == 0:
        print(" ".join(message.split()), file=sys.stderr)  # one line, whatever a library's message held
    return status


def _internal_error(exc: BaseException) -> int:
    """A bug in granel: one line for the user, the traceback when GRANEL_DEBUG is set."""
    if os.environ.get(DEBUG_VARIABLE):
        raise exc
    return _fail(f"granel: internal error: {type(exc).__name__}: {exc} (a bug in granel; rerun with "
                 f"{DEBUG_VARIABLE}=1 for the traceback, and please report it)", 3)


if __name__ == "__main__":
    sys.exit(main())
