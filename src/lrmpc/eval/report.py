"""Reports of a benchmark run directory: ``summary.csv``, ``report.md`` and one zone figure per scenario.

Input: ``DIR/episodes.jsonl`` (one :func:`~lrmpc.eval.metrics.episode_record` per line; rows with
``"outcome": "error"`` are crashed episodes) and, if present, ``DIR/config.json``.

* Records are read by :func:`lrmpc.eval.records.read_records` (the one reader: a damaged last line
  is skipped, an invalid line anywhere else is an error naming the line, a key kept once: its first
  non-error record); each repair is a warning and a note in the report.
* A file with no record is an error (``ValueError``): there is nothing to report.
* Error records (crashed episodes) count as failures in SR and the outcome shares (``Error (%)``),
  are listed separately, and are left out of the means (:mod:`lrmpc.eval.aggregate`).

Every file is written atomically (a temporary file in ``DIR``, then ``os.replace``). matplotlib
is imported only to draw the figures, through its Agg canvas (no pyplot, no global backend change).
"""

from __future__ import annotations

import csv
import io
import json
import warnings
from pathlib import Path

from lrmpc.eval import metrics as _metrics
from lrmpc.eval.aggregate import BOOTSTRAP_RESAMPLES, CONFIDENCE, ERROR_OUTCOME, record_order, summarize
from lrmpc.eval.metrics import ZONE_NAMES, Metric
from lrmpc.eval.paper_values import (
    PAPER_COLUMNS,
    PAPER_TABLE,
    PAPER_TABLE_NUMBER,
    paper_method_name,
    paper_method_names,
    paper_row,
)
from lrmpc.eval.records import CONFIG_FILE, EPISODES_FILE, read_records
from lrmpc.io import write_atomic
from lrmpc.planning.registry import privileged_methods

SUMMARY_FILE = "summary.csv"
REPORT_FILE = "report.md"
FIGURE_DPI = 120
MISSING = "—"


class ReportWarning(UserWarning):
    """Something in the run directory was skipped or repaired while reading it."""


def _warn(message: str, notes: list[str]) -> None:
    notes.append(message)
    warnings.warn(message, ReportWarning, stacklevel=3)


def read_episodes(path: Path, notes: list[str] | None = None) -> list[dict]:
    """The records of ``episodes.jsonl`` (:func:`lrmpc.eval.records.read_records`); each repair (a
    dropped last line, ignored duplicates) is added to ``notes`` and warned as a :class:`ReportWarning`."""
    notes = [] if notes is None else notes
    repairs: list[str] = []
    records, _ = read_records(path, repairs)
    for message in repairs:
        _warn(message, notes)
    return records


def _safe_name(text: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in text)


def summary_csv(rows: list[dict]) -> str:
    """The summary rows as CSV text (columns in first-seen order; empty cells for undefined values)."""
    columns: dict[str, None] = {}
    for row in rows:
        columns.update(dict.fromkeys(row))
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(columns), lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: "" if row.get(k) is None else row[k] for k in columns})
    return buf.getvalue()


def _fmt(value, digits: int = 2, scale: float = 1.0) -> str:
    return MISSING if value is None else f"{value * scale:.{digits}f}"


def _with_ci(row: dict, name: str, digits: int = 2, scale: float = 1.0) -> str:
    value, low, high = row.get(name), row.get(f"{name}_ci_low"), row.get(f"{name}_ci_high")
    if value is None:
        return MISSING
    text = _fmt(value, digits, scale)
    if low is not None and high is not None:
        text += f" [{_fmt(low, digits, scale)}, {_fmt(high, digits, scale)}]"
    return text


def sr_with_ci(row: dict | None) -> str:
    """A row's success rate in percent with its 95% interval, ``"94 [88, 97]"`` (``MISSING`` without one)."""
    return MISSING if row is None else _with_ci(row, "sr", 0, 100.0)


def method_scenario_grid(rows: list[dict], methods, scenarios, cell) -> list[list[str]]:
    """The SR-style table body: one line per method, ``[method] + [cell(method, s, row) for s in scenarios]``
    with ``row`` the summary row of (method, s) or None; rows of :func:`lrmpc.eval.aggregate.summarize`."""
    by = {(r["method"], r["scenario"]): r for r in rows}
    return [[m] + [cell(m, s, by.get((m, s))) for s in scenarios] for m in methods]


def _md_table(header: list[str], body: list[list[str]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    return lines + ["| " + " | ".join(cells) + " |" for cells in body]


_MAIN = (
    ("SR (%)", "sr", 1, 100.0),
    ("T (s)", "time_mean", 2, 1.0),
    ("L (m)", "path_mean", 2, 1.0),
    ("T_succ (s)", "time_succ_mean", 2, 1.0),
    ("L_succ (m)", "path_succ_mean", 2, 1.0),
)
#: Outcome rates with their Wilson intervals, then every metric with a column (its declaration).
_RATES = (("Coll. (%)", "collision_rate"), ("Timeout (%)", "timeout_rate"), ("Error (%)", "error_rate"))


def _columns() -> list[tuple[str, tuple[Metric, ...]]]:
    """``(title, metrics)`` of each column of :data:`lrmpc.eval.metrics.METRICS` (a metric that
    ``joins`` shares the column before it)."""
    columns: list[tuple[str, tuple[Metric, ...]]] = []
    for m in _metrics.METRICS:
        if m.joins and columns:
            columns[-1] = (columns[-1][0], (*columns[-1][1], m))
        elif m.column is not None:
            columns.append((m.column, (m,)))
    return columns


def _extra_titles() -> list[str]:
    return [title for title, _ in _RATES] + [title for title, _ in _columns()]


def _extra_cells(row: dict | None) -> list[str]:
    if row is None:
        return [MISSING] * len(_extra_titles())
    cells = [_with_ci(row, key, 1, 100.0) for _, key in _RATES]
    for _, metrics in _columns():
        cells.append(" / ".join(_fmt(row.get(m.summary_field), m.digits, m.scale) for m in metrics))
    return cells


def scenario_table(scenario: str, rows: list[dict], *, paper: bool = False) -> list[str]:
    """Markdown lines of one scenario's table in the layout of the paper's Tables I-IV, then the extra columns."""
    header = ["Method", "N"]
    for title, name, *_ in _MAIN:
        header.append(title)
        if paper and name in PAPER_COLUMNS:
            header.append("paper")
    header += _extra_titles() + ["Errors"]
    body = []
    for row in rows:
        ref = paper_row(scenario, row["method"]) if paper else None
        cells = [
            row["method"] + (" (privileged)" if row["method"] in privileged_methods() else ""),
            str(row["n_episodes"]),
        ]
        for _, name, digits, scale in _MAIN:
            cells.append(_with_ci(row, name, digits, scale))
            if paper:
                cells.append(_fmt(ref[name], digits, scale) if ref else MISSING)
        body.append(cells + _extra_cells(row) + [str(row["n_errors"])])
    if paper:
        ran = {paper_method_name(r["method"]) for r in rows}
        for method in paper_method_names():
            ref = paper_row(scenario, method)
            if ref is None or method in ran:
                continue
            cells = [f"{method} (paper only)", MISSING]
            for _, name, digits, scale in _MAIN:
                cells += [MISSING, _fmt(ref[name], digits, scale)]
            body.append(cells + _extra_cells(None) + [MISSING])
    return _md_table(header, body)


def sr_table(rows: list[dict], methods, scenarios, *, paper: bool = True) -> list[str]:
    """Markdown: SR (%) with its 95% Wilson interval per method (rows) and scenario (columns) from the
    summary rows of :func:`lrmpc.eval.aggregate.summarize`; ``paper``: the paper's SR beside each cell."""

    def cell(method, scenario, row):
        if not paper:
            return sr_with_ci(row)
        ref = paper_row(scenario, method)
        return f"{sr_with_ci(row)} / {_fmt(ref['sr'], 0, 100) if ref else MISSING}"

    header = "SR % ours [95% CI] / paper" if paper else "SR % [95% CI]"
    return _md_table([header] + list(scenarios), method_scenario_grid(rows, methods, scenarios, cell))


def headroom_lines(rows: list[dict]) -> list[str]:
    """``oracle SR - method SR`` (percentage points) for every method of one scenario's rows, when a
    privileged oracle ran there: what knowing what no robot knows would add (empty otherwise)."""
    lines = []
    for oracle in (r for r in rows if r["method"] in privileged_methods() and r.get("sr") is not None):
        parts = [
            f"{r['method']} {100 * (oracle['sr'] - r['sr']):+.1f}"
            for r in rows
            if r["method"] not in privileged_methods() and r.get("sr") is not None
        ]
        if parts:
            lines.append(
                f"Headroom ({oracle['method']} SR - method SR, points; {oracle['method']} is privileged: "
                f"it knows what no robot does, docs/methods.md): " + ", ".join(parts) + "."
            )
    return lines


def zone_table(rows: list[dict]) -> list[str]:
    """Markdown lines of the zone entry / time ratios (the numbers behind the zone figure)."""
    header = ["Method", "Humans"] + [f"{z} entry / time" for z in ZONE_NAMES]
    body = [
        [r["method"], str(r["n_humans_total"])]
        + [f"{_fmt(r[f'zone_{z}_entry_ratio'], 3)} / {_fmt(r[f'zone_{z}_time_ratio'], 3)}" for z in ZONE_NAMES]
        for r in rows
    ]
    return _md_table(header, body)


def zone_figure_png(scenario: str, rows: list[dict]) -> bytes:
    """PNG of the zone entry ratio (bars, black left axis) and zone time ratio (red markers, right axis) per zone."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8.0, 4.5))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    ax2 = ax.twinx()
    n = max(len(rows), 1)
    width = 0.8 / n
    hatches = ("", "//", "..", "xx", "\\\\", "oo", "--", "++")
    markers = ("o", "s", "^", "D", "v", "P", "X", "*")
    for i, row in enumerate(rows):
        xs = [k - 0.4 + width * (i + 0.5) for k in range(len(ZONE_NAMES))]
        entry = [row[f"zone_{z}_entry_ratio"] or 0.0 for z in ZONE_NAMES]
        time = [row[f"zone_{z}_time_ratio"] or 0.0 for z in ZONE_NAMES]
        shade = str(0.25 + 0.6 * i / max(n - 1, 1))
        ax.bar(
            xs,
            entry,
            width,
            color=shade,
            edgecolor="black",
            hatch=hatches[i % len(hatches)],
            label=f"{row['method']} entry",
        )
        ax2.plot(
            xs,
            time,
            color="red",
            marker=markers[i % len(markers)],
            linestyle=":",
            markersize=7,
            label=f"{row['method']} time",
        )
    ax.set_xticks(range(len(ZONE_NAMES)), [z.capitalize() for z in ZONE_NAMES])
    ax.set_ylabel("Zone entry ratio", color="black")
    ax.tick_params(axis="y", colors="black")
    ax2.set_ylabel("Zone time ratio", color="red")
    ax2.tick_params(axis="y", colors="red")
    ax2.spines["right"].set_color("red")
    ax.set_ylim(0.0, max(1.0, ax.get_ylim()[1]))
    ax2.set_ylim(0.0, None)
    ax.set_title(f"Zone entry and time ratios: {scenario}")
    handles = ax.get_legend_handles_labels()
    handles2 = ax2.get_legend_handles_labels()
    ax.legend(handles[0] + handles2[0], handles[1] + handles2[1], fontsize=8, loc="upper left", ncol=2)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=FIGURE_DPI)
    return buf.getvalue()


def _config_lines(config: dict | None) -> list[str]:
    if not config:
        return []
    scalars = {k: v for k, v in config.items() if isinstance(v, (str, int, float, bool)) or v is None}
    lists = {k: v for k, v in config.items() if isinstance(v, list) and all(isinstance(x, (str, int)) for x in v)}
    lines = [f"- {k}: `{v}`" for k, v in scalars.items()]
    lines += [f"- {k}: {', '.join(f'`{x}`' for x in v)}" for k, v in lists.items()]
    return ["## Configuration", "", *lines, ""] if lines else []


def render_report(
    rows: list[dict],
    errors: list[dict],
    notes: list[str],
    config: dict | None,
    *,
    paper: bool = False,
    figures: dict[str, str] | None = None,
) -> str:
    """The text of ``report.md``."""
    n_total = sum(r["n_episodes"] for r in rows)
    crashed = (
        f"{len(errors)} of them crashed: counted as failures in SR and the outcome shares (Error %), "
        "left out of the means and zone ratios."
        if errors
        else "none crashed."
    )
    out = ["# Benchmark report", "", f"{n_total} episodes in {len(rows)} (method, scenario) cells; {crashed}", ""]
    out += _config_lines(config)
    if notes:
        out += ["## Warnings", "", *[f"- {n}" for n in notes], ""]
    scenarios = list(dict.fromkeys(r["scenario"] for r in rows))
    for scenario in scenarios:
        cell_rows = [r for r in rows if r["scenario"] == scenario]
        number = PAPER_TABLE_NUMBER.get(scenario)
        out += [f"## {scenario}" + (f" (paper Table {number})" if number else ""), ""]
        out += scenario_table(scenario, cell_rows, paper=paper and scenario in PAPER_TABLE)
        headroom = headroom_lines(cell_rows)
        if headroom:
            out += ["", *headroom]
        out += ["", "Zone entry / time ratios:", ""] + zone_table(cell_rows) + [""]
        if figures and scenario in figures:
            out += [f"![zone ratios, {scenario}]({figures[scenario]})", ""]
    if errors:
        out += ["## Crashed episodes", "", *_crashed_table(errors), ""]
    level = int(round(CONFIDENCE * 100))
    out += [
        "## Definitions",
        "",
        f"SR, collision, timeout and error rates over all N episodes (a crashed episode is a failure) with "
        f"{level}% Wilson intervals; means with {level}% percentile-bootstrap intervals ({BOOTSTRAP_RESAMPLES} "
        "seeded resamples of the records sorted by episode). T and L are averaged over all episodes that ran, "
        "T_succ and L_succ over successful ones; zone ratios divide by the humans of all episodes "
        "(paper Sec. IV-D). Every per-episode metric is defined in `lrmpc.eval.metrics`, every aggregate in "
        "`lrmpc.eval.aggregate`." + (" Paper values: the paper's Tables I-IV." if paper else ""),
        "",
    ]
    return "\n".join(out)


def _crashed_table(errors: list[dict]) -> list[str]:
    """The crashed episodes as a table: method, scenario, episode and the error's first 200 characters."""
    return _md_table(
        ["Method", "Scenario", "Episode", "Error"],
        [
            [
                str(e.get("method")),
                str(e.get("scenario")),
                str(e.get("episode")),
                str(e.get("error", "")).replace("|", "\\|").replace("\n", " ")[:200],
            ]
            for e in errors
        ],
    )


def write_report(run_dir: Path, *, paper: bool = False) -> list[Path]:
    """Write ``summary.csv``, ``report.md`` and ``zones_<scenario>.png`` into ``run_dir``; the paths written."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise FileNotFoundError(f"run directory not found: {run_dir}")
    episodes = run_dir / EPISODES_FILE
    if not episodes.is_file():
        raise FileNotFoundError(f"no {EPISODES_FILE} in {run_dir}")
    notes: list[str] = []
    records = read_episodes(episodes, notes)
    if not records:
        raise ValueError(f"{episodes} holds no episode record: nothing to report")
    errors = sorted((r for r in records if r.get("outcome") == ERROR_OUTCOME), key=record_order)  # not file order
    config = None
    if (run_dir / CONFIG_FILE).is_file():
        try:
            config = json.loads((run_dir / CONFIG_FILE).read_text(encoding="utf-8"))
        except json.JSONDecodeError as exc:
            _warn(f"{run_dir / CONFIG_FILE}: not valid JSON ({exc.msg}); ignored", notes)
    rows = [r for r in summarize(records) if r["n_episodes"] > 0]
    written = [write_atomic(run_dir / SUMMARY_FILE, summary_csv(rows).encode("utf-8"))]
    figures: dict[str, str] = {}
    for scenario in dict.fromkeys(r["scenario"] for r in rows):
        name = f"zones_{_safe_name(scenario)}.png"
        png = zone_figure_png(scenario, [r for r in rows if r["scenario"] == scenario])
        written.append(write_atomic(run_dir / name, png))
        figures[scenario] = name
    text = render_report(
        rows, errors, notes, config if isinstance(config, dict) else None, paper=paper, figures=figures
    )
    written.insert(1, write_atomic(run_dir / REPORT_FILE, text.encode("utf-8")))
    return written
