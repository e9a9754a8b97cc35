"""Verification and parameter sweeps across a Ray cluster.

Sampling paths is embarrassingly parallel, and ``cellc`` makes it exact: path ``i``
of a verification always draws from stream ``i`` of the seed, whichever process
simulates it. :func:`verify` runs path ranges as Ray tasks and merges their partial
statistics with the same code as ``cellc merge``, so its result equals
:meth:`cellc.Cell.verify` with the same options, number for number (only the measured
``seconds`` differ: they are the sum of the tasks' times).

- Estimates (``P=?``, ``R=?``, bounds with ``method="ci"``/``"apmc"``) need a number of
  paths known in advance; it is split into ``shards`` ranges.
- The SPRT stops at a sample nobody knows in advance: it runs in rounds. Each round
  simulates the next paths of every undecided property in ``shards`` ranges; the
  merge feeds the outcomes to Wald's test in path order and either decides (where the
  single-process run decides) or says how many more paths are worth a round.

:func:`sweep` evaluates a grid of parameter overrides (``interrupt``, ``repair_s``,
``speed``), one Ray task per point, and returns a table.

Ray is imported only when these functions run; ``ray.init()`` is called if Ray is not
initialised yet (connect to a cluster first with ``ray.init(address=...)``).
"""

from __future__ import annotations

import itertools
import json
import time
from typing import TYPE_CHECKING, Any, Callable, Dict, Iterable, List, Mapping, Optional, Sequence

from . import _native

if TYPE_CHECKING:  # pragma: no cover
    from . import Cell

__all__ = ["verify", "sweep", "shard_ranges"]

def _ray():
    try:
        import ray
    except ImportError as e:  # pragma: no cover - depends on the installation
        raise ImportError("cellc.distributed needs Ray: pip install 'ray>=2.9'") from e
    if not ray.is_initialized():
        ray.init()
    return ray


def shard_ranges(start: int, end: int, shards: int) -> List[tuple]:
    """``start..end`` cut into ``shards`` contiguous ranges of near-equal size (empty
    ones left out)."""
    if shards < 1:
        raise ValueError("shards must be at least 1")
    n = end - start
    cuts = [start + (n * k) // shards for k in range(shards + 1)]
    return [(a, b) for a, b in zip(cuts, cuts[1:]) if a < b]


def _part(cell: "Cell", start: int, end: int, only: Optional[List[int]], opts: Dict[str, Any]) -> str:
    return cell.native.part(start, end, only=only, **opts)


def _split(part_json: str) -> Dict[str, str]:
    """A part's properties, each as a one-property part (JSON), by property name."""
    p = json.loads(part_json)
    out = {}
    for prop in p["properties"]:
        one = dict(p)
        one["properties"] = [prop]
        out[prop["name"]] = json.dumps(one)
    return out


def verify(
    cell: "Cell",
    *,
    shards: int = 4,
    first_round: int = 2048,
    method: Optional[str] = None,
    alpha: float = 0.01,
    beta: float = 0.01,
    delta: float = 0.01,
    confidence: float = 0.99,
    width: float = 0.01,
    max_path: int = 10_000,
    seed: int = 0,
    check: bool = False,
    scheduler: str = "random",
    episodes: Optional[int] = None,
) -> Dict[str, Any]:
    """:meth:`cellc.Cell.verify` on a Ray cluster: the same dict, the same numbers.

    ``shards`` Ray tasks per round; ``first_round`` paths in the SPRT's first round
    (later rounds are sized from the test's own estimate of what it still needs).
    The result also has ``rounds`` (SPRT rounds run) and ``tasks`` (Ray tasks run).
    """
    if shards < 1:
        raise ValueError("shards must be at least 1")
    if first_round < 1:
        raise ValueError("first_round must be at least 1")
    ray = _ray()
    opts = dict(
        method=method,
        alpha=alpha,
        beta=beta,
        delta=delta,
        confidence=confidence,
        width=width,
        max_path=max_path,
        seed=seed,
        check=check,
        scheduler=scheduler,
        episodes=episodes,
    )
    # Bad options are refused here, before any task runs; the empty part also tells
    # which properties are estimates and how many paths they need.
    t0 = time.perf_counter()
    probe = json.loads(cell.native.part(0, 0, **opts))
    # The probe built (and trained) the scheduler once, as `Cell.verify` does.
    train_s = time.perf_counter() - t0
    names = [p["name"] for p in probe["properties"]]
    remote_part = ray.remote(_part)
    cell_ref = ray.put(cell)
    pieces: Dict[str, List[str]] = {n: [] for n in names}
    todo = list(range(len(names)))
    start = {i: 0 for i in todo}
    size = {}
    for i, p in enumerate(probe["properties"]):
        # An estimate's paths are known in advance; a parameter error needs one
        # (empty) part to be reported; the SPRT starts with `first_round`.
        size[i] = p["needed"] if p.get("needed") is not None else (0 if p.get("error") else first_round)
    reports: Dict[int, Any] = {}
    rounds = tasks = 0
    while todo:
        rounds += 1
        # One batch of tasks per distinct range (estimates and SPRTs share ranges in
        # the first round).
        groups: Dict[tuple, List[int]] = {}
        for i in todo:
            groups.setdefault((start[i], start[i] + size[i]), []).append(i)
        futures = []
        for (a, b), idx in groups.items():
            for lo, hi in shard_ranges(a, b, shards) or [(a, a)]:
                futures.append(remote_part.remote(cell_ref, lo, hi, idx, opts))
        tasks += len(futures)
        for text in ray.get(futures):
            for name, one in _split(text).items():
                pieces[name].append(one)
        next_todo = []
        for i in todo:
            merged = json.loads(_native.merge_parts(pieces[names[i]]))
            if merged["more"]:
                m = merged["more"][0]
                start[i] = m["from"]
                size[i] = max(int(m["suggested"]), 64)
                next_todo.append(i)
            else:
                reports[i] = merged["properties"][0]
        todo = next_todo
    return {
        "cell": cell.name,
        "seed": seed,
        "scheduler": scheduler,
        "train_s": train_s,
        "properties": [reports[i] for i in range(len(names))],
        "rounds": rounds,
        "tasks": tasks,
    }


def sweep(
    cell: "Cell",
    parameters: Mapping[str, Sequence[Any]],
    fn: Optional[Callable[["Cell"], Mapping[str, Any]]] = None,
    *,
    as_dataframe: Optional[bool] = None,
) -> Any:
    """Evaluate ``fn`` on the cell under every combination of parameter overrides.

    ``parameters`` maps override names (``interrupt``, ``repair_s``, ``speed``) to the
    values to try; the grid is their product, one Ray task per point. ``fn(cell)``
    returns a dict of results (default: the mean, minimum and maximum cycle time of
    200 greedy cycles). The table has one row per point: the parameters, then
    ``fn``'s fields. It is a ``pandas.DataFrame`` when pandas is installed (or
    ``as_dataframe=True``), else a list of dicts; rows are in grid order.
    """
    allowed = {"interrupt", "repair_s", "speed"}
    bad = set(parameters) - allowed
    if bad:
        raise ValueError(f"unknown parameters {sorted(bad)} (sweepable: {sorted(allowed)})")
    keys = list(parameters)
    grid = [dict(zip(keys, values)) for values in itertools.product(*(parameters[k] for k in keys))]
    # Points that do not compile are refused before the cluster is used.
    for point in grid:
        cell.with_overrides(**point)
    ray = _ray()
    f = fn if fn is not None else _default_metric
    remote = ray.remote(_evaluate)
    cell_ref = ray.put(cell)
    rows = ray.get([remote.remote(cell_ref, point, f) for point in grid])
    if as_dataframe is False:
        return rows
    try:
        import pandas as pd
    except ImportError:
        if as_dataframe:
            raise
        return rows
    return pd.DataFrame(rows)


def _default_metric(c: "Cell") -> Dict[str, Any]:
    r = c.simulate(scheduler="greedy", cycles=200, seed=0)
    return {"avg_s": r["avg_s"], "min_s": r["min_s"], "max_s": r["max_s"]}


def _evaluate(cell: "Cell", point: Dict[str, Any], fn: Callable[["Cell"], Mapping[str, Any]]) -> Dict[str, Any]:
    out = dict(fn(cell.with_overrides(**point)))
    row = dict(point)
    for k, v in out.items():
        row[k if k not in row else f"result_{k}"] = v
    return row
