"""``granel example``, ``granel check``, ``granel import`` and ``granel export``: granel's files
and other programs'."""

from __future__ import annotations

from pathlib import Path

from ..errors import InputError
from ..files.publish import refuse_inputs_as_outputs

__all__ = ['add_example', 'add_check', 'add_import', 'add_export', 'container_option']


def add_example(sub):
    p = sub.add_parser("example", help="write the bundled example run (a small pushing flow simulated with LAMMPS)",
                       description="Copy granel's bundled example run file, to try `granel measure` on real DEM data.")
    p.add_argument("out", type=Path, help="where to write the run file (.h5)")
    p.add_argument("--overwrite", action="store_true", help="replace OUT if it exists")
    p.set_defaults(func=_cmd_example)


def _cmd_example(args) -> int:
    import shutil
    from importlib import resources

    from ..files.publish import check_output_file, write_new
    from ..files.runfile.schema import check_replaceable

    # --overwrite replaces a run file only
    check_output_file(args.out, args.overwrite, "", lambda path: check_replaceable(str(path)), "example.h5")
    src = resources.files("granel") / "data" / "example-push.h5"
    with resources.as_file(src) as path:
        write_new(args.out, lambda tmp: shutil.copyfile(path, tmp), args.overwrite)
    from ..files.runfile import load

    with load(args.out) as run:
        print(f"wrote {args.out}: {len(run)} frames, t = {run.times[0]:.2f} to {run.times[-1]:.2f} tau, "
              f"{len(run[0])} particles in the first frame")
    return 0


def add_check(sub):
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
    from ..files.check import check_run, salvage_run

    if args.salvage is not None:
        report = salvage_run(args.run, args.salvage, overwrite=args.overwrite, progress=not args.quiet)
        print(report)
        print(f"wrote {args.salvage}: the {len(report.readable)} readable frames")
        return 0
    report = check_run(args.run, progress=not args.quiet)
    print(report)
    return 0 if report.intact else 1


def add_import(sub):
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
        epilog=("examples: granel import lammps --input in.silo --particles 'silo.*.dump' --pairs contacts.dump "
                "--out run.h5 (columns, time step and container from the script);  "
                "granel import lammps --particles 'part.*.dump.gz' --pairs pair.dump "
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
    p.add_argument("--input", type=Path, metavar="SCRIPT",
                   help="lammps: the input script that wrote the dumps; the contact columns (c_ID[k]), the time step "
                        "and the container (its wall fixes) are read from it as LAMMPS executes it (lmp -skiprun -echo, "
                        "in an empty folder; granel's own reader where LAMMPS cannot run it here), and what was read "
                        "is printed (docs/import.md)")
    p.add_argument("--var", nargs="+", default=[], metavar="NAME=VALUE",
                   help="lammps: values of the script's variables given on LAMMPS's command line (-var NAME VALUE)")
    p.add_argument("--container", metavar="SPEC",
                   help="where the walls and the base are, when the box reaches beyond them: planes as 'x=LO:HI "
                        "z=BASE:' (d; an empty side is open), or 'infer' (from the wall contacts). Default: the "
                        "script's wall fixes with --input, else the dumps' box. Stored in the run file and used by "
                        "measure, tracers and study")
    p.add_argument("--dt", type=float, help="time step, turning timesteps into times (when the dumps have no ITEM: TIME; "
                                            "LIGGGHTS's never have)")
    p.add_argument("--skip-bad", action="store_true", help="skip bad snapshots (and damaged files) and list them at the end")
    p.add_argument("--precision", choices=("mixed", "double"), default="mixed", help="run-file precision (default mixed)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing run file")
    p.add_argument("--quiet", "-q", action="store_true", help="no progress")
    p.set_defaults(func=_cmd_import)


def container_option(spec: str | None):
    """``--container``: None, ``"infer"``, or the planes it gives (:meth:`Container.parse`)."""
    from ..model.container import Container

    if spec is None or spec.strip() == "infer":
        return None if spec is None else "infer"
    return Container.parse(spec, source="--container")


def _cmd_import(args) -> int:
    from ..files.importers import import_run
    from ..files.importers.lammps import expand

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
    if args.input is not None:
        inputs["--input"] = args.input
    variables = {}
    for item in args.var:
        name, sep, value = item.partition("=")
        if not sep or not name:
            raise InputError(f"--var {item}: expected NAME=VALUE, e.g. --var dir=out")
        variables[name] = value
    if variables and args.input is None:
        raise InputError("--var gives values to the input script's variables, so it needs --input SCRIPT")
    refuse_inputs_as_outputs({"--out": args.out}, inputs)
    summary = import_run(args.out, args.particles, args.pairs, walls, columns=columns, dt=args.dt,
                         skip_bad=args.skip_bad, overwrite=args.overwrite, precision=args.precision,
                         progress=not args.quiet, source=args.source, liggghts=liggghts or None,
                         script=args.input, variables=variables, container=container_option(args.container))
    for note in summary.notes:
        print(note)
    lo, hi = summary.particles
    print(f"wrote {args.out}: {summary.frames} frames of {lo}{'' if lo == hi else f' to {hi}'} particles")
    if summary.skipped:
        print(f"skipped {len(summary.skipped)} bad snapshot(s):")
        for message in summary.skipped:
            print(f"  {message}")
    return 0


def add_export(sub):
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
    p.add_argument("--overwrite", action="store_true",
                   help="particles: replace an existing dump (only a LAMMPS text dump; never a run or fields file); "
                        "vtk: replace an earlier export in --out (its .vtr, .vtp and .pvd files, nothing else)")
    p.set_defaults(func=_cmd_export)


def _cmd_export(args) -> int:
    from ..files.exporters import fields_to_vtk
    from ..measurement.per_particle import particles_dump

    if args.format == "particles":
        if args.fields is None:
            raise InputError("export particles needs --fields FIELDS.nc (the fields measured on the run)")
        if args.tracers is not None:
            raise InputError("--tracers is for export vtk")
        refuse_inputs_as_outputs({"--out": args.out}, {"the run file": args.source, "--fields": args.fields})
        n = particles_dump(args.source, args.fields, args.out, overwrite=args.overwrite)
        print(f"wrote {n} snapshots to {args.out} (open it in OVITO)")
        return 0
    if args.out.exists() and not args.out.is_dir():
        raise InputError(f"--out {args.out}: not a folder; the export writes several files into a folder")
    refuse_inputs_as_outputs({"--out": args.out}, {"the fields file": args.source, "--tracers": args.tracers})
    files = fields_to_vtk(args.source, args.out, tracers=args.tracers, overwrite=args.overwrite)
    print(f"wrote {len(files)} files to {args.out} (open {args.out / 'fields.pvd'} in ParaView)")
    return 0
