"""Benchmark: training time of the boosting stage (topomap.boosting).

Standalone script: ``python benchmarks/training.py [--samples 100000] [--rounds 200]``.
Prints a table of wall-clock times (median of ``--repeat`` runs) and the load average at start
and end, because the machine is shared.

Data: realistic-ish synthetic features — 3 classes with overlapping Gaussian features (class
means shifted by a fraction of a standard deviation, random per feature) plus a few
integer-valued columns (Poisson counts, like the gap counts), 46 columns in all.
"""

import argparse
import os
import statistics
import time

import numba
import numpy as np

from topomap.boosting import fit_adaboost, fit_decision_list


def synthetic(n, n_feat=46, n_int=8, seed=0):
    rng = np.random.default_rng(seed)
    labels = rng.choice(3, size=n, p=[0.5, 0.35, 0.15])
    means = rng.normal(scale=0.6, size=(3, n_feat))
    x = means[labels] + rng.normal(size=(n, n_feat))
    rates = rng.uniform(1, 8, size=(3, n_int))
    x[:, :n_int] = rng.poisson(rates[labels])
    return x.astype(np.float32), labels


def timed(fn, repeat):
    """(median wall seconds, median CPU seconds of this process, last result)."""
    times, cpus, out = [], [], None
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        out = fn()
        times.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    return statistics.median(times), statistics.median(cpus), out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=100_000)
    ap.add_argument("--features", type=int, default=46)
    ap.add_argument("--rounds", type=int, default=200)
    ap.add_argument("--cells", type=int, default=1_000_000, help="samples for histogram timing")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--repeat", type=int, default=1)
    args = ap.parse_args()
    numba.set_num_threads(args.threads)
    print(f"load average at start: {os.getloadavg()}")
    print(f"{args.samples} samples x {args.features} features, T = {args.rounds}, "
          f"{args.threads} threads, median of {args.repeat}")

    x, labels = synthetic(args.samples, args.features)
    classes = ("room", "corridor", "doorway")
    # warm up (compile or load the numba cache) on a tiny problem
    xs, ls = synthetic(500, args.features, seed=1)
    fit_decision_list(xs, ls, classes, n_rounds=3)

    rows = []
    y = np.where(labels == 0, 1, -1)
    t, c, b = timed(lambda: fit_adaboost(x, y, n_rounds=args.rounds), args.repeat)
    rows.append(("fit_adaboost room vs rest", t, c, f"T={b.n_weak} (includes the sort)"))
    models = {}
    for order, refit in (("exhaustive", True), ("heuristic", True), ("exhaustive", False)):
        t, c, (model, rep) = timed(lambda: fit_decision_list(x, labels, classes, n_rounds=args.rounds,
                                                             order=order, refit=refit), args.repeat)
        models.setdefault(order, model)
        n_fit = sum(not e["reused_by_negation"] for e in rep["binary"]) + (
            len(rep["final"]) if rep["refit"] else 0)
        rows.append((f"fit_decision_list {order}{'' if refit else ' no refit'}", t, c,
                     f"{n_fit} fits, order {'-'.join(rep['chosen_order'])}, "
                     f"val rate {rep['validation_rate']:.3f}"))

    xc, _ = synthetic(args.cells, args.features, seed=2)
    model = models["exhaustive"]
    t, c, z = timed(lambda: model.histogram(xc), max(args.repeat, 3))
    rows.append((f"DecisionList.histogram {args.cells} samples", t, c,
                 f"{sum(b.n_weak for b in model.boosts)} stumps"))

    print(f"{'what':42s} {'wall s':>8s} {'cpu s':>8s}  notes")
    for what, sec, cpu, note in rows:
        print(f"{what:42s} {sec:8.2f} {cpu:8.2f}  {note}")
    print(f"load average at end: {os.getloadavg()}")


if __name__ == "__main__":
    main()
