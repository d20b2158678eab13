"""``granel zone``: the shear zones of split-bottom runs (granel.validation), side by side in a folder."""

from __future__ import annotations

from pathlib import Path

from ..errors import InputError, MissingInputError, OutputExistsError

__all__ = ["add_zone"]


def add_zone(sub):
    p = sub.add_parser(
        "zone",
        help="measure the shear zone of split-bottom runs: the velocity profile across the split, its "
             "error-function width slab by slab, side by side",
        description=(
            "For each split-bottom run (granel run split-bottom), the time-averaged sliding velocity across the "
            "split in 1 d slabs and its error-function centre and width, each with a block-bootstrap interval; "
            "two runs are compared slab by slab (engines, seeds), three or more layers of different heights give "
            "the power law of the top slab's width against the height. Writes zone.md, zone.json and figures "
            "into --out (docs/validation.md)."
        ),
        epilog="example: granel run split-bottom --out split.h5 && granel zone split.h5 --out zone",
    )
    add_report_arguments(p, "split-bottom", "granel zone", "the second half of each flow")
    p.set_defaults(func=_cmd_zone)


def add_report_arguments(p, preset: str, command: str, default_window: str) -> None:
    """The arguments of a validation report command: the runs of ``preset``, --out, --names, --window,
    --overwrite."""
    p.add_argument("runs", nargs="+", type=Path, help=f"{preset} run files (granel run {preset})")
    p.add_argument("--out", "-o", type=Path, required=True, help=f"folder to write (new, or one {command} wrote)")
    p.add_argument("--names", nargs="+", metavar="NAME", help="a name for each run in the tables (default: file names)")
    p.add_argument("--window", metavar="A:B", help=f"the time window in tau (default: {default_window})")
    p.add_argument("--overwrite", action="store_true", help=f"replace the files of an earlier {command} in --out")


def _window(text):
    if text is None:
        return None
    try:
        a, b = (float(v) for v in text.split(":"))
    except ValueError:
        raise InputError(f"--window {text!r}: give START:STOP in tau, e.g. --window 15:30") from None
    if not b > a:
        raise InputError(f"--window {text!r}: the end must come after the start")
    return a, b


def check_report_folder(out: Path, overwrite: bool, is_own, command: str = "granel zone") -> None:
    """Refuse an --out that is a file, or a folder with files ``command`` did not write (``is_own(out)``
    says whether it did), or one it did without ``overwrite``."""
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {out} is a file; give a folder for {command}'s tables and figures")
    if out.is_dir() and any(out.iterdir()):
        if not is_own(out):
            raise OutputExistsError(f"--out {out} holds files that {command} did not write; choose a new folder")
        if not overwrite:
            raise OutputExistsError(f"--out {out} holds an earlier {command}; pass --overwrite to replace it")


def run_names(args) -> list[str]:
    """The runs' names (``--names``, else the files' names), refused where they do not match the runs one
    for one or two would share a figure's file name, or a run file is missing."""
    from ..validation.zone_report import slug

    names = args.names or [p.stem for p in args.runs]
    if len(names) != len(args.runs):
        raise InputError(f"--names: {len(names)} names for {len(args.runs)} runs; give one name per run")
    if len({slug(n) for n in names}) != len(names):
        what = "--names" if args.names else "the run files' names"
        raise InputError(f"{what}: two runs would share a name or a figure's file name ({', '.join(names)}); give "
                         "each its own with --names")
    for path in args.runs:
        if not path.exists():
            raise MissingInputError(f"{path}: no such run file")
    return names


def run_report(args, report, is_own, command: str, stem: str) -> int:
    """What a validation report command does with its arguments (:func:`add_report_arguments`): the runs
    named, the window read, --out checked (``is_own``: whether ``command`` wrote a folder), the runs opened
    and ``report(runs, out, window)`` writing ``stem``.md, ``stem``.json and the figures into --out."""
    from contextlib import ExitStack

    from ..files.runfile import load

    names = run_names(args)
    window = _window(args.window)
    check_report_folder(args.out, args.overwrite, is_own, command)
    args.out.mkdir(parents=True, exist_ok=True)
    with ExitStack() as stack:
        runs = {n: stack.enter_context(load(p)) for n, p in zip(names, args.runs)}
        report(runs, args.out, window)
    print(f"wrote {args.out / (stem + '.md')}, {args.out / (stem + '.json')} and the figures")
    return 0


def _cmd_zone(args) -> int:
    from ..validation.zone_report import is_zone_folder, zone_report

    return run_report(args, zone_report, is_zone_folder, "granel zone", "zone")
