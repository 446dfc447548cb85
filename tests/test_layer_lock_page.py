"""The "Layers that hold their place" cell of book/dem_accuracy.md must discriminate: it passes on the committed
benchmarks/results/layer_lock.json and fails on each null of it (starts that agree, a drifting stack, spread grains,
overlapping stacks, wide (chained) layers, layers present in a third of the samples only)."""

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
    cell = src.split("### Layers that hold their place")[1].split("```{code-cell} ipython3")[1].split("```")[0]
    old = 'lock = json.loads((repo / "benchmarks/results/layer_lock.json").read_text())'
    assert old in cell
    return cell.replace(":tags: [hide-input]", "").replace(old, "lock = LOCK")


def _agree(d):
    d["now"]["certificate"].update(certified=True, chi=1.2)


def _drift(d):
    d["summary"]["within"]["large_on_top"] = 0.2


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
    exec(_cell(), {"LOCK": lock, "json": json, "np": np, "pd": pd, "plt": plt, "print": lambda *a, **k: None})
    plt.close("all")


def test_the_cell_passes_on_the_committed_measurement():
    _run(json.loads((REPO / "benchmarks" / "results" / "layer_lock.json").read_text()))


@pytest.mark.parametrize("null", [_agree, _drift, _spread, _overlap, _wide, _unlayered])
def test_the_cell_fails_on_each_null(null):
    lock = copy.deepcopy(json.loads((REPO / "benchmarks" / "results" / "layer_lock.json").read_text()))
    null(lock)
    with pytest.raises(AssertionError):
        _run(lock)
