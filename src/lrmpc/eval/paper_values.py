"""The paper's own results (Tables I-IV of the LR-MPC paper), as one data table.

``PAPER_TABLE[scenario][method]`` is ``(SR %, mean T s, mean L m, mean T_succ s, mean L_succ m)``
in the order of :data:`PAPER_COLUMNS`, copied from the paper; ``method`` is the
paper's name of a method, the ``paper`` field of its spec in :mod:`lrmpc.planning.registry`.
"""

from __future__ import annotations

#: Summary-row fields (:mod:`lrmpc.eval.aggregate`) that the paper's five columns correspond to.
#: The paper reports SR in percent; our ``sr`` is a fraction.
PAPER_COLUMNS: tuple[str, ...] = ("sr", "time_mean", "path_mean", "time_succ_mean", "path_succ_mean")
#: Table number of each scenario in the paper.
PAPER_TABLE_NUMBER: dict[str, str] = {
    "free-aware": "I",
    "obstacle-aware": "II",
    "free-unaware": "III",
    "obstacle-unaware": "IV",
}

# fmt: off
PAPER_TABLE: dict[str, dict[str, tuple[float, float, float, float, float]]] = {
    "free-aware": {        # Table I
        "ORCA":    (72, 42.02, 26.61, 39.20, 26.68),
        "SF":      (71, 42.36, 25.15, 39.54, 25.74),
        "AttnRNN": (74, 35.90, 50.60, 31.20, 49.67),
        "HR-MPC":  (93, 34.82, 29.55, 34.59, 29.31),
        "LR-MPC":  (98, 35.47, 30.72, 35.19, 30.53),
    },
    "obstacle-aware": {    # Table II
        "ORCA":    (65, 42.68, 26.74, 39.13, 26.78),
        "SF":      (57, 44.76, 24.45, 41.37, 25.98),
        "AttnRNN": (29, 25.43, 36.12, 33.24, 50.33),
        "HR-MPC":  (89, 35.29, 29.12, 34.71, 29.24),
        "LR-MPC":  (93, 37.33, 32.54, 36.44, 31.87),
    },
    "free-unaware": {      # Table III
        "ORCA":    (50, 44.40, 30.20, 39.54, 30.14),
        "SF":      (57, 39.86, 24.22, 40.04, 27.61),
        "AttnRNN": (72, 34.08, 49.92, 31.27, 50.48),
        "HR-MPC":  (74, 30.21, 25.70, 34.03, 28.83),
        "LR-MPC":  (81, 34.22, 29.57, 35.66, 31.05),
    },
    "obstacle-unaware": {  # Table IV
        "ORCA":    (46, 45.40, 28.44, 40.88, 30.03),
        "SF":      (48, 42.19, 24.94, 41.38, 28.97),
        "AttnRNN": (21, 22.62, 33.81, 32.12, 51.85),
        "HR-MPC":  (71, 30.59, 25.24, 34.46, 29.08),
        "LR-MPC":  (80, 34.44, 29.89, 34.97, 30.79),
    },
}
# fmt: on


def _normalise(name: str) -> str:
    return "".join(ch for ch in name.lower() if ch.isalnum())


def paper_method_name(method: str) -> str | None:
    """The paper's name of one of our methods (``"lr-mpc-paper"``, ``"lr_mpc_paper"`` -> ``"LR-MPC"``;
    from the registry's specs, spelling of dashes, underscores and case aside), or None. A registered
    paper name spelt exactly (``"LR-MPC"``) maps to itself; otherwise the registered method's own name
    decides (the flagship ``lr-mpc`` has no paper row, although it is spelt like the paper's ``LR-MPC``)."""
    from lrmpc.planning.registry import PLANNERS

    if any(s.paper == method for s in PLANNERS.values()):
        return method
    key = _normalise(method)
    return next((s.paper for s in PLANNERS.values() if _normalise(s.name) == key), None)


def paper_method_names() -> list[str]:
    """The paper's names of the registered methods that it reports, in table order."""
    from lrmpc.planning.registry import PLANNERS, paper_methods

    return [PLANNERS[m].paper for m in paper_methods()]


def paper_row(scenario: str, method: str) -> dict[str, float] | None:
    """The paper's values for (scenario, method) keyed like :data:`PAPER_COLUMNS` (``sr`` as a fraction), or None."""
    name = paper_method_name(method)
    values = PAPER_TABLE.get(scenario, {}).get(name) if name else None
    if values is None:
        return None
    row = dict(zip(PAPER_COLUMNS, (float(v) for v in values), strict=True))
    row["sr"] /= 100.0
    return row
