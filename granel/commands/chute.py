"""``granel chute``: inclined-chute runs measured (granel.validation): the exact momentum balance depth by
depth, the profile and its Bagnold fit, the bulk's phi and I, side by side in a folder."""

from __future__ import annotations

from .zone import _window, add_report_arguments, check_report_folder, run_names

__all__ = ["add_chute"]


def add_chute(sub):
    p = sub.add_parser(
        "chute",
        help="measure inclined-chute runs: the stress ratio against tan(theta) and the normal stress against "
             "the weight above, depth by depth; the Bagnold profile; phi and I of the bulk",
        description=(
            "For each inclined-chute run (granel run inclined-chute), the steady window (the layer's mean "
            "velocity and kinetic energy constant within 5 %), and over it, in 1 d slabs, the time-averaged "
            "contact plus kinetic stress against the exact balance of a steady uniform flow (T_zx / -T_zz = "
            "tan(theta), -T_zz = the weight above), phi, v_x and its Bagnold fit, each with a block-bootstrap "
            "interval; runs at several angles give mu = tan(theta) against the bulk's I. Writes chute.md, "
            "chute.json and a figure per run into --out (docs/validation.md)."
        ),
        epilog="example: granel run inclined-chute --out chute.h5 && granel chute chute.h5 --out chute",
    )
    add_report_arguments(p, "inclined-chute", "granel chute", "the steady window, else the second half of the flow")
    p.set_defaults(func=_cmd_chute)


def _cmd_chute(args) -> int:
    from contextlib import ExitStack

    from ..files.runfile import load
    from ..validation.chute_report import chute_report, is_chute_folder

    names = run_names(args)
    window = _window(args.window)
    check_report_folder(args.out, args.overwrite, is_chute_folder, "granel chute")
    args.out.mkdir(parents=True, exist_ok=True)
    with ExitStack() as stack:
        runs = {n: stack.enter_context(load(p)) for n, p in zip(names, args.runs)}
        chute_report(runs, args.out, window)
    print(f"wrote {args.out / 'chute.md'}, {args.out / 'chute.json'} and the figures")
    return 0
