"""Wall time of PENN training per epoch on a dataset of the paper's size (about 40k samples).

    .venv/bin/python benchmarks/penn_train_time.py --samples 40000 --epochs 5 --threads 1

Synthetic features of the real dimension (schema v1, D = 64) and a smooth heteroscedastic label;
the per-epoch cost does not depend on what the labels mean. Prints seconds per epoch (training
pass + validation) and the extrapolation to typical run lengths. With early stopping a real run
ends long before the 1000-epoch cap.
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=40000)
    ap.add_argument("--epochs", type=int, default=5)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--hidden", type=int, default=128)
    args = ap.parse_args()

    import torch

    from lrmpc.learning.features import FEATURE_SCHEMA
    from lrmpc.learning.train import TrainConfig, train_penn

    torch.set_num_threads(args.threads)
    rng = np.random.default_rng(0)
    x = rng.normal(size=(args.samples, FEATURE_SCHEMA["dim"])).astype(np.float32)
    y = (np.sin(x[:, 0]) + x[:, 1] ** 2 + (0.1 + 0.3 * (x[:, 2] > 0)) * rng.standard_normal(len(x))).astype(np.float32)
    t = time.perf_counter()
    res = train_penn(x, y, config=TrainConfig(max_epochs=args.epochs), arch={"hidden": args.hidden})
    wall = time.perf_counter() - t
    per = wall / res.summary["epochs_run"]
    print(
        f"{args.samples} samples, D={x.shape[1]}, width {args.hidden}, {args.threads} thread(s): "
        f"{per:.2f} s/epoch ({res.summary['epochs_run']} epochs in {wall:.1f} s)"
    )
    for n in (100, 300, 1000):
        print(f"  {n:4d} epochs ~ {per * n / 60:.1f} min")


if __name__ == "__main__":
    main()
