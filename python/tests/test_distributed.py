"""Ray on a local cluster: distributed verification equals single-process verification
exactly, and sweeps return their grid."""

import pytest

import cellc
import cellc.distributed as dist
from conftest import ROOT


def without_seconds(report):
    return [{k: v for k, v in p.items() if k != "seconds"} for p in report["properties"]]


@pytest.mark.parametrize(
    "name, opts",
    [
        ("small_glue", dict(seed=3, width=0.05)),
        ("underbody", dict(seed=8, width=0.06, check=True, method="ci")),
        ("small_glue", dict(seed=2, width=0.1, scheduler="greedy")),
    ],
)
def test_distributed_verify_equals_verify(ray_local, name, opts):
    cell = cellc.compile(ROOT / "examples" / f"{name}.cell")
    whole = cell.verify(**opts)
    # A small first round makes the SPRTs take several rounds.
    d = dist.verify(cell, shards=3, first_round=100, **opts)
    for k in ("cell", "seed", "scheduler"):
        assert d[k] == whole[k]
    assert without_seconds(d) == without_seconds(whole)
    assert d["tasks"] >= 3
    if opts.get("method") is None:
        assert d["rounds"] >= 2


def test_distributed_verify_refuses_bad_options(ray_local):
    cell = cellc.compile(ROOT / "examples" / "small_glue.cell")
    with pytest.raises(ValueError, match="width"):
        dist.verify(cell, width=2.0)
    with pytest.raises(ValueError, match="shards"):
        dist.verify(cell, shards=0)


def test_a_3x3_sweep_returns_9_rows(ray_local):
    cell = cellc.compile(ROOT / "examples" / "small_glue.cell")
    grid = {"interrupt": [0.0, 0.05, 0.2], "repair_s": [2.0, 10.0, 30.0]}
    rows = dist.sweep(
        cell,
        grid,
        lambda c: {"avg_s": c.simulate(scheduler="greedy", cycles=100, seed=1)["avg_s"]},
        as_dataframe=False,
    )
    assert len(rows) == 9
    assert [(r["interrupt"], r["repair_s"]) for r in rows] == [
        (i, r) for i in grid["interrupt"] for r in grid["repair_s"]
    ]
    by = {(r["interrupt"], r["repair_s"]): r["avg_s"] for r in rows}
    # No interruptions: the repair time does not matter; many and long ones cost.
    assert by[(0.0, 2.0)] == by[(0.0, 30.0)]
    assert by[(0.2, 30.0)] > by[(0.2, 2.0)] > by[(0.0, 2.0)]
    # Each row is what the same evaluation gives in this process.
    local = cellc.compile(ROOT / "examples" / "small_glue.cell", interrupt=0.05, repair_s=10.0)
    assert by[(0.05, 10.0)] == local.simulate(scheduler="greedy", cycles=100, seed=1)["avg_s"]
    with pytest.raises(ValueError, match="unknown parameters"):
        dist.sweep(cell, {"gravity": [1.0]})
