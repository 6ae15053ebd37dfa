"""PENN share of an LR-MPC decision: features + ensemble prediction + uncertainty filters, 64 candidates.

    .venv/bin/python benchmarks/studies/penn_latency.py --repeats 2000

An untrained PENN of the default architecture (3 members x 5 layers, width 128; the latency does not
depend on the weights) on 64 candidates for an observation with 30 sensed humans and one obstacle.
torch runs with one thread (``torch.set_num_threads(1)``), the numpy path with one BLAS thread
(``OPENBLAS/OMP/MKL_NUM_THREADS=1`` unless set, as the CLI does: with two OpenBLAS threads on the
loaded 2 cores the numpy p99 was 124 ms instead of 0.5 ms). Prints median / p95 / p99 ms
per call for: features, torch ``PENN.predict``, ``NumpyPENN.predict``, the filters, and the sum.
Single process; on a shared machine the tails are noisy, compare medians.
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):  # before numpy: see lrmpc.cli.main
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402


def timeit(fn, repeats: int, warmup: int = 100) -> np.ndarray:
    for _ in range(warmup):
        fn()
    out = np.empty(repeats)
    for i in range(repeats):
        t = time.perf_counter()
        fn()
        out[i] = time.perf_counter() - t
    return out * 1e3


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=2000)
    ap.add_argument("--candidates", type=int, default=64)
    ap.add_argument("--humans", type=int, default=30)
    ap.add_argument("--hidden", type=int, default=128)
    args = ap.parse_args()

    import torch

    from lrmpc.learning.features import FEATURE_SCHEMA, candidate_features
    from lrmpc.learning.penn import PENN, PENNConfig
    from lrmpc.risk.filters import filter_candidates
    from lrmpc.sim.types import HumanArrays, Observation, RobotState, StaticObstacles

    torch.set_num_threads(1)
    rng = np.random.default_rng(0)
    n = args.humans
    a, r = rng.uniform(0, 2 * np.pi, n), rng.uniform(0.8, 5.0, n)
    obs = Observation(
        time=0.0,
        robot=RobotState(np.zeros(2), np.array([0.5, 0.1]), 0.3, 1.0, np.array([8.0, 2.0])),
        humans=HumanArrays(
            np.stack([r * np.cos(a), r * np.sin(a)], 1), rng.normal(0, 0.7, (n, 2)), np.full(n, 0.3), np.arange(n)
        ),
        obstacles=StaticObstacles(np.array([[2.0, 1.0]]), np.array([1.0])),
        dt=0.25,
        sensing_range=5.0,
    )
    cands = rng.uniform(-3, 3, (args.candidates, 2))
    guide = np.array([4.0, 1.0])
    model = PENN(PENNConfig(in_dim=FEATURE_SCHEMA["dim"], hidden=args.hidden), seed=0)
    model.fit_scalers(rng.normal(size=(500, FEATURE_SCHEMA["dim"])), rng.normal(size=500))
    model.eval()
    fast = model.numpy_predictor()
    feats = candidate_features(obs, cands, guide)
    mu, var = model.predict(feats)
    mu_n, var_n = fast.predict(feats)
    print(f"torch vs numpy max |d mu| {np.abs(mu - mu_n).max():.2e}, max rel d var {np.abs(var / var_n - 1).max():.2e}")

    rows = {
        "features": timeit(lambda: candidate_features(obs, cands, guide), args.repeats),
        "predict (torch)": timeit(lambda: model.predict(feats), args.repeats),
        "predict (numpy)": timeit(lambda: fast.predict(feats), args.repeats),
        "filters": timeit(lambda: filter_candidates(mu, var, 0.5, 0.1, 1.0), args.repeats),
    }

    def pipeline(predict):
        f = candidate_features(obs, cands, guide)
        m, v = predict(f)
        return filter_candidates(m, v, 0.5, 0.1, 1.0)

    rows["total (torch)"] = timeit(lambda: pipeline(model.predict), args.repeats)
    rows["total (numpy)"] = timeit(lambda: pipeline(fast.predict), args.repeats)
    print(f"{args.candidates} candidates, {n} humans, width {args.hidden}, {args.repeats} calls, torch threads 1")
    print(f"{'':18s} {'median':>8s} {'p95':>8s} {'p99':>8s}  ms")
    for name, t in rows.items():
        print(f"{name:18s} {np.median(t):8.3f} {np.percentile(t, 95):8.3f} {np.percentile(t, 99):8.3f}")


if __name__ == "__main__":
    main()
