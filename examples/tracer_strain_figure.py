"""Figure: Lagrangian elements on a real LAMMPS drainage, fit residual and Hencky strain |E| against time.

    granel run tall-silo --size demo --until 8 --out tall.h5
    granel measure tall.h5 --out fields.nc && granel tracers tall.h5 --fields fields.nc --out tracers.nc
    python examples/tracer_strain_figure.py tracers.nc [OTHER.nc ...] --labels LABEL ... --out strain.png

One row per tracers file (e.g. a run before and after a fix), two panels:
the affine fit's rms residual (d) and |E|, one line per tracer while it is
alive inside the flow.
"""

from __future__ import annotations

import argparse

import xarray as xr
from matplotlib.figure import Figure


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("tracers", nargs="+")
    ap.add_argument("--labels", nargs="+")
    ap.add_argument("--out", required=True)
    args = ap.parse_args(argv)
    labels = args.labels or args.tracers
    fig = Figure(figsize=(10, 3.4 * len(args.tracers)), layout="constrained")
    axes = fig.subplots(len(args.tracers), 2, squeeze=False)
    for row, (path, label) in enumerate(zip(args.tracers, labels)):
        ds = xr.open_dataset(path)
        t = ds.time.values
        for k in range(ds.sizes["tracer"]):
            alive = ds.alive.isel(tracer=k).values.astype(bool)
            start = f"({float(ds.x_start[k]):.1f}, {float(ds.z_start[k]):.1f}) d"
            axes[row, 0].plot(t[alive], ds.fit_residual.isel(tracer=k).values[alive], marker=".", label=start)
            axes[row, 1].plot(t[alive], ds.E_norm.isel(tracer=k).values[alive], marker=".", label=start)
        axes[row, 0].set_yscale("log")
        axes[row, 0].set_ylim(1e-4, 30)
        axes[row, 0].set_ylabel("rms fit residual (d)")
        axes[row, 1].set_ylabel("Hencky strain |E|")
        for ax in axes[row]:
            ax.set_xlabel(r"t ($\tau$)")
            ax.set_title(f"{label}", fontsize=10)
        axes[row, 1].legend(title="tracer start (x, z)", fontsize=7)
        ds.close()
    fig.suptitle("Lagrangian elements (5d x 8d x 5d) in the demo tall-silo drainage, LAMMPS", fontsize=11)
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
