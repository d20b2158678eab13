"""``granel measure``, ``granel tracers`` and ``granel plot``: fields, Lagrangian elements and maps of a run."""

from __future__ import annotations

import os
import sys
from pathlib import Path

from ..errors import InputError, MissingInputError, OutputExistsError
from ..files.publish import (check_png_output, forget_temporary, refuse_inputs_as_outputs, remove_stale_temporaries,
                             write_new)

__all__ = ['add_measure', 'add_tracers', 'add_plot']


def add_measure(sub):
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
    p.add_argument("--container", metavar="SPEC",
                   help="planes of the walls and the base, in place of the run's box: 'x=LO:HI z=BASE:' (d; an "
                        "empty side is open) or 'infer' (from the wall contacts). Default: the container the run "
                        "was imported with, else its box")
    p.add_argument("--plot", type=Path, metavar="PNG", help="also draw maps of phi, p, mu and |D0| of the last record")
    p.add_argument("--workers", type=int, default=1, metavar="N",
                   help="measure frames in N processes (results identical to one process); default 1, at most the "
                        "cores this process may use (more are warned of and not started)")
    p.add_argument("--threads", type=int, metavar="T",
                   help="threads per process for the per-cell sums (results identical for any T); "
                        "default: the cores this process may use, shared out among the --workers (1 per task "
                        "with --scheduler)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="measure on a Dask cluster: the scheduler's address, tcp://host:8786 or tls://host:8786 "
                        "(needs pip install 'granel[dask]'; every worker must see the run file at the same path, "
                        "and checks it is this run). Dask sends tasks and results as pickles, so the cluster can "
                        "run code here: connect only to a cluster you trust, over tls:// on a shared network")
    for option, what in (("--tls-ca-file", "the certificate authority's certificate (PEM)"),
                         ("--tls-cert", "this client's certificate (PEM)"),
                         ("--tls-key", "this client's private key (PEM; default: in --tls-cert)")):
        p.add_argument(option, type=Path, metavar="PEM",
                       help=f"with a tls:// --scheduler: {what}; default dask's configuration (distributed.comm.tls)")
    p.add_argument("--overwrite", action="store_true", help="replace --out if it exists")
    p.add_argument("--quiet", "-q", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_measure)


def _cmd_measure(args) -> int:
    from ..files.fields import FieldsWriter
    from ..plotting import field_maps
    from ..measurement.fields import measure_run
    from ..measurement.run import capped_workers, parse_frames, window_groups
    from ..files.fields import provenance
    from ..files.runfile import load

    if args.plot is not None:  # before measuring: refused now, not after the work
        check_png_output(args.plot, args.overwrite, "--plot")
    if args.workers < 1:
        raise InputError(f"--workers must be at least 1, got {args.workers}")
    if args.threads is not None and args.threads < 1:
        raise InputError(f"--threads must be at least 1, got {args.threads}")
    if args.scheduler is not None and args.workers > 1:
        raise InputError("--scheduler measures on a Dask cluster and --workers in local processes: give one of them")
    if args.block_stride is not None and args.block is None:
        raise InputError("--block-stride steps between blocks, so it needs --block BX BY BZ (the block size in cells)")
    if args.threads is not None:
        _check_threads(args.threads, args.workers)
    refuse_inputs_as_outputs({"--out": args.out, "--plot": args.plot}, {"the run file": args.run})
    for output in (args.out, args.plot):  # what a killed measurement of these outputs left
        if output is not None:
            remove_stale_temporaries(output)
    from ..files.importers.container_of import resolve_container

    run = load(args.run)
    say_if_unfinished(run)
    frames = parse_frames(args.frames, len(run))
    container = resolve_container(args.container, run, frames)
    if container is not None:
        container.check(run[frames[0]], f"{args.run}, frame {frames[0]}")
        print(f"container: {container} ({container.source}" + "".join(f"; {k}: {w}" for k, w in container.planes.items())
              + ")")
    elif "container" in run.metadata:
        print(f"container: {run.metadata['container']['lo']} to {run.metadata['container']['hi']} (stored in the run, "
              f"from {run.metadata['container'].get('source')})")
    groups = window_groups(frames, args.window, args.window_stride)
    if not groups:
        raise InputError(
            f"the selection holds {len(frames)} frames, fewer than one window of {args.window}; nothing written"
        )
    # the frames in the order of the records (a window's frames in turn): a reversed or shuffled selection is
    # recorded as it was measured, so that tracers refuse it instead of pairing records with other frames
    measured = [k for group in groups for k in group]
    attrs = {
        **provenance(run, measured),
        "cell": list(args.cell),
        "block": list(args.block) if args.block else "",
        "block_stride": list(args.block_stride) if args.block_stride else "",
        "window": args.window,
        "window_stride": args.window_stride or args.window,
        "min_particles": args.min_particles,
        "container": "" if container is None else container.spec,
    }
    workers = args.workers if args.workers == 1 else capped_workers(args.workers, len(groups), "--workers")
    last = writer = None
    try:
        with FieldsWriter(args.out, attrs=attrs, overwrite=args.overwrite) as writer:  # refuses an existing --out
            for ds in measure_run(
                run, cell=tuple(args.cell), frames=frames, window=args.window, window_stride=args.window_stride,
                progress=not args.quiet, workers=workers, block=args.block, block_stride=args.block_stride,
                min_particles=args.min_particles, threads=args.threads, scheduler=args.scheduler, container=container,
                security=_tls_security(args),
            ):
                writer.append(ds)
                last = ds
    except KeyboardInterrupt:  # Ctrl-C: the partial fields go (the run is the data; measure it again)
        if writer is not None and writer.part is not None:
            writer.part.unlink(missing_ok=True)
            forget_temporary(writer.part)
        raise
    print(f"wrote {writer.n_records} records on a {dict(last.sizes)} grid to {args.out}")
    if args.plot is not None:
        write_new(args.plot, lambda tmp: field_maps(last, tmp), args.overwrite)
        print(f"wrote maps of the last record (t = {last.attrs['time']:.2f} tau) to {args.plot}")
    return 0


def add_tracers(sub):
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
    from ..files.fields import check_replaceable_netcdf, load_fields
    from ..files.publish import publish, temporary_beside
    from ..files.runfile import load
    from ..lagrangian.tracers import Tracers

    refuse_inputs_as_outputs({"--out": args.out}, {"the run file": args.run, "--fields": args.fields})
    remove_stale_temporaries(args.out)
    if args.out.exists() and not args.overwrite:
        raise OutputExistsError(f"{args.out} exists; choose another --out or pass --overwrite")
    check_replaceable_netcdf(args.out, "granel tracers")
    if args.out.is_dir():
        raise InputError(f"--out {args.out} is a directory; give a file name (e.g. {args.out}/tracers.nc)")
    if not args.out.parent.is_dir():
        raise MissingInputError(f"--out {args.out}: the folder {args.out.parent} does not exist; create it first")
    tracers = Tracers(spacing=args.spacing, start=args.start, min_particles=args.min_particles, window=args.window)
    with load(args.run) as run:
        say_if_unfinished(run)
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
        forget_temporary(part)
        raise
    alive = history.alive.values.astype(bool)
    print(f"wrote {args.out}: {history.sizes['tracer']} tracers over {history.sizes['time']} snapshots; "
          f"{int(alive[:, -1].sum())} still inside the flow at the end")
    return 0


def add_plot(sub):
    p = sub.add_parser("plot", help="draw maps of measured fields from a fields file as a PNG",
                       description="Draw x-z maps of measured fields (averaged over y) at one time of a fields file.")
    p.add_argument("fields", type=Path, help="fields file written by `granel measure`")
    p.add_argument("--out", "-o", type=Path, required=True, help="PNG file to write")
    p.add_argument("--time-index", type=int, default=-1, help="which record (default -1, the last)")
    p.add_argument("--vars", nargs="+", default=["phi", "p", "mu", "D0_norm"], help="variables to map")
    p.add_argument("--overwrite", action="store_true", help="replace --out if it exists (a PNG image only)")
    p.set_defaults(func=_cmd_plot)


def _cmd_plot(args) -> int:
    from ..files.fields import load_fields
    from ..plotting import field_maps

    refuse_inputs_as_outputs({"--out": args.out}, {"the fields file": args.fields})
    check_png_output(args.out, args.overwrite, "--out")
    ds = load_fields(args.fields)
    missing = [name for name in args.vars if name not in ds]
    if missing:
        raise InputError(f"--vars: {', '.join(missing)} not in {args.fields}; it holds {', '.join(ds.data_vars)}")
    n = ds.sizes["time"]
    if not -n <= args.time_index < n:
        raise InputError(f"--time-index {args.time_index} is outside the file's {n} records")
    rec = ds.isel(time=args.time_index)
    rec.attrs["time"] = float(rec.time)
    write_new(args.out, lambda tmp: field_maps(rec, tmp, variables=args.vars), args.overwrite)
    print(f"wrote {args.out}")
    return 0


def _check_threads(threads: int, workers: int) -> None:
    """Refuse, before any work, more measurement threads than the cap, per process or in all the workers."""
    from ..measurement import threads as cap

    cap.resolve_threads(threads)  # the cap per process, with its message
    processes = min(workers, cap.available_cores())
    if processes > 1 and threads * processes > cap.max_threads():
        raise InputError(f"--threads {threads} in each of {processes} --workers is {threads * processes} threads, "
                         f"more than {cap.max_threads()} ({cap.MAX_THREADS_PER_CORE} per core on this machine's "
                         f"{cap.available_cores()}, at least {cap.MIN_THREAD_CAP}): give fewer --threads, or leave "
                         "it out (the cores shared out among the workers)")


def say_if_unfinished(run) -> None:
    """One line on stderr when the run's writer did not finish it (``Run.complete`` False)."""
    if run.complete is False:
        print(f"note: {run.path} was not finished by its writer (interrupted, stopped by an error, or still "
              f"running): its {len(run)} frames are whole, but more were to follow", file=sys.stderr)


def _tls_security(args):
    """A ``distributed.Security`` from --tls-ca-file/--tls-cert/--tls-key (None when none is given)."""
    given = {name: getattr(args, name) for name in ("tls_ca_file", "tls_cert", "tls_key")}
    if not any(given.values()):
        return None
    if args.scheduler is None:
        raise InputError("--tls-ca-file, --tls-cert and --tls-key are for a tls:// --scheduler; give its address")
    for name, path in given.items():
        if path is not None and not path.is_file():
            raise MissingInputError(f"--{name.replace('_', '-')} {path}: no such file")
    if given["tls_ca_file"] is None or given["tls_cert"] is None:
        raise InputError("a tls:// scheduler needs --tls-ca-file and --tls-cert (and --tls-key unless the key is in "
                         "the certificate's file)")
    from distributed import Security  # noqa: PLC0415 - the dask extra

    return Security(tls_ca_file=str(given["tls_ca_file"]), tls_client_cert=str(given["tls_cert"]),
                    tls_client_key=None if given["tls_key"] is None else str(given["tls_key"]),
                    require_encryption=True)
