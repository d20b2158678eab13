"""The fluidity tests' memory (granel.study.fluidity): bounded by the size of one flow's rows whatever the
number of bootstrap resamples, and refused with one clear line where the machine has less than they need.

At the paper size the bootstrap's memo once kept every resample's bytes as its key (4 readings x 101 fits
of 77 MiB: 31 GiB, the analysis killed by the kernel); benchmarks/bench_analysis_memory.py measures the
paper size, this test a short, narrow silo whose rows are 7.3 MiB (300 frames x 160 cells)."""

from __future__ import annotations

import tracemalloc

import pytest

from benchmarks.bench_analysis_memory import paper_cells
from granel.errors import InputError
from granel.study import fluidity as study

#: a tall drain's grid cut short and narrow: 8 x 1 x 20 cells of 2.5 d, a packing 25 d high (80 elements), 300 frames
SHORT_BOX = ((-10.0, 0.0, -10.0), (10.0, 8.0, 40.0))


@pytest.fixture(scope="module")
def cells():
    return paper_cells(300, box=SHORT_BOX, top=25.0)


def test_the_bootstrap_keeps_no_resample(cells):
    rows, _ = study._series(cells)
    tracemalloc.start()
    try:
        record = study.fluidity_of_flow(cells, n_boot=3)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert record["solution"]["A"]["value"] is not None
    # the rows, their making's temporaries, one resample, the averaging's: 40 MiB measured; the memo of every
    # resample's bytes held 4 x 4 more copies of the rows (139 MiB measured, 31 GiB at the paper size)
    assert peak < 6 * rows.nbytes + 10 * 2**20, (peak / 2**20, rows.nbytes / 2**20)


def test_too_little_memory_is_one_clear_line_before_allocating(cells):
    need = study.memory_needed(cells)
    assert need > 3 * 300 * 8 * 20 * 20 * 8
    with pytest.raises(InputError) as e:
        study.check_memory(cells, available=need // 2)
    text = str(e.value)
    assert "\n" not in text and "300 frames x 160 cells" in text and "GiB is free" in text and "--steady" in text
    study.check_memory(cells, available=2 * need)
    free = study.available_memory()
    assert free is None or free > 0
