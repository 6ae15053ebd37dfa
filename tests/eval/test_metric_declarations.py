"""A metric is declared once (lrmpc.eval.metrics.METRICS): the summary and the report follow from it."""

from __future__ import annotations

import csv

from lrmpc.eval import metrics, runner
from lrmpc.eval.metrics import Metric
from lrmpc.eval.records import EPISODES_FILE, read_records
from lrmpc.eval.report import write_report


def test_one_declaration_adds_the_summary_field_and_the_report_column(tmp_path, short, monkeypatch):
    out = tmp_path / "run"
    runner.run_benchmark(runner.plan_benchmark("orca", str(short), episodes=2, workers=1), out)
    records, _ = read_records(out / EPISODES_FILE)
    steps = [r["n_steps"] for r in records]
    monkeypatch.setattr(
        metrics,
        "METRICS",
        (
            *metrics.METRICS,
            Metric("n_steps", column="Steps / max", digits=1),
            Metric("n_humans", reduce="max", joins=True, digits=0),
        ),
    )
    write_report(out)
    (row,) = list(csv.DictReader((out / "summary.csv").open()))
    assert float(row["n_steps_mean"]) == sum(steps) / 2
    assert int(float(row["n_humans"])) == max(r["n_humans"] for r in records)
    header, _, cells = (out / "report.md").read_text().split("## short")[1].strip().splitlines()[:3]
    titles = [t.strip() for t in header.strip("|").split("|")]
    values = [c.strip() for c in cells.strip("|").split("|")]
    assert titles[-2] == "Steps / max" and titles[-1] == "Errors"
    assert values[-2] == f"{sum(steps) / 2:.1f} / {max(r['n_humans'] for r in records)}"
