"""The "Layers at different heights" cell of book/dem_accuracy.md must discriminate: it passes on the committed
benchmarks/results/layer_lock.json and fails on each null of it (starts that agree, a small-on-top stack that is not
held or that drifts, a large-on-top stack that holds, spread grains, overlapping stacks, wide (chained) layers,
layers present in a third of the samples only)."""

import copy
import json
from pathlib import Path

import matplotlib
import numpy as np
import pandas as pd
import pytest

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

REPO = Path(__file__).parents[1]


def _cell() -> str:
    src = (REPO / "book" / "dem_accuracy.md").read_text()
    cell = src.split("### Layers at different heights")[1].split("```{code-cell} ipython3")[1].split("```")[0]
    old = 'lock = json.loads((repo / "benchmarks/results/layer_lock.json").read_text())'
    assert old in cell
    return cell.replace(":tags: [hide-input]", "").replace(old, "lock = LOCK")


def _agree(d):
    d["now"]["certificate"].update(certified=True, chi=1.2)


def _not_held(d):
    d["summary"]["within"]["small_on_top"] = 0.2


def _sot_drifts(d):
    d["summary"]["starts"]["small_on_top"]["drift_per_1000"].update(rate=-0.4, se=0.05)


def _lot_holds(d):
    d["summary"]["starts"]["large_on_top"]["drift_per_1000"].update(rate=-0.02, se=0.05)


def _lot_as_slow_as_sot(d):
    sot = d["summary"]["starts"]["small_on_top"]["drift_per_1000"]
    d["summary"]["starts"]["large_on_top"]["drift_per_1000"].update(rate=-4 * abs(sot["rate"]), se=0.1 * abs(sot["rate"]))


def _fast_closing(d):
    d["summary"]["starts"]["large_on_top"]["drift_per_1000"].update(rate=-5.0, se=0.5)


def _closing_within_the_run(d):
    """A drift that closes the gap in under the run's remaining time but over 10^4 time units: t pushed back by
    10^6, past any closing time these drifts give (a fixed 5 x 10^4 stopped failing once the measured drift slowed
    to -0.29 d^s per 1000, a closing time of ~62,000)."""
    for r in d["samples"]["large_on_top"]:
        r["t"] -= 1e6


def _spread(d):
    d["summary"]["starts"]["small_on_top"]["commonest"] = {"large": 5, "lanes": 0}


def _overlap(d):
    for g in d["summary"]["starts"]["large_on_top"]["stack"]:
        g["z"] -= 40


def _wide(d):
    for g in d["summary"]["starts"]["small_on_top"]["stack"]:
        g["width"] = 3.0


def _unlayered(d):
    for s in d["summary"]["starts"].values():
        s["stack"] = [g | {"share": 0.3} for g in s["stack"]]


def _run(lock):
    from bidiseg.dem import catalogue

    exec(_cell(), {"LOCK": lock, "json": json, "np": np, "pd": pd, "plt": plt, "catalogue": catalogue,
                   "print": lambda *a, **k: None})
    plt.close("all")


def test_the_cell_passes_on_the_committed_measurement():
    _run(json.loads((REPO / "benchmarks" / "results" / "layer_lock.json").read_text()))


@pytest.mark.parametrize("null", [_agree, _not_held, _sot_drifts, _lot_holds, _lot_as_slow_as_sot, _fast_closing,
                                  _closing_within_the_run, _spread, _overlap, _wide, _unlayered])
def test_the_cell_fails_on_each_null(null):
    lock = copy.deepcopy(json.loads((REPO / "benchmarks" / "results" / "layer_lock.json").read_text()))
    null(lock)
    with pytest.raises(AssertionError):
        _run(lock)
