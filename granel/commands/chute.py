"""``granel chute``: inclined-chute runs measured (granel.validation): the exact momentum balance depth by
depth, the profile and its Bagnold fit, the bulk's phi and I, side by side in a folder."""

from __future__ import annotations

from .zone import add_report_arguments, run_report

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
    from ..validation.chute_report import chute_report, is_chute_folder

    return run_report(args, chute_report, is_chute_folder, "granel chute", "chute")
