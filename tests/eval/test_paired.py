"""``lrmpc compare``: the exact McNemar test against scipy's binomial test, pairing by episode."""

from __future__ import annotations

import json

import pytest
from scipy.stats import binomtest

from lrmpc.cli.main import main
from lrmpc.eval.paired import CompareError, mcnemar_exact, paired_rows


@pytest.mark.parametrize("b,c", [(0, 0), (1, 0), (3, 9), (8, 16), (11, 6), (20, 20), (0, 12), (40, 61)])
def test_mcnemar_exact_is_the_two_sided_binomial_test(b, c):
    ref = 1.0 if b + c == 0 else binomtest(b, b + c, 0.5).pvalue
    assert mcnemar_exact(b, c) == pytest.approx(ref, rel=1e-12)
    assert mcnemar_exact(b, c) == mcnemar_exact(c, b)


def _rec(method, scenario, episode, outcome, intimate, personal, humans=10, time_s=30.0, seed=0):
    return {
        "method": method,
        "scenario": scenario,
        "seed": seed,
        "episode": episode,
        "outcome": outcome,
        "n_humans": humans,
        "zone_intimate_entered": intimate,
        "zone_personal_entered": personal,
        "time_s": time_s,
    }


def test_paired_rows_by_hand():
    a = [
        _rec("a", "s", 0, "success", 1, 4, time_s=30.0),
        _rec("a", "s", 1, "success", 2, 5, time_s=40.0),
        _rec("a", "s", 2, "collision", 0, 1),
        _rec("a", "s", 3, "success", 0, 2),  # B has no episode 3: not paired
        _rec("a", "s", 4, "error", 0, 0),  # crashed: a failure, no zones
    ]
    b = [
        _rec("b", "s", 0, "success", 3, 6, time_s=36.0),
        _rec("b", "s", 1, "timeout", 1, 3),
        _rec("b", "s", 2, "success", 2, 2),
        _rec("b", "s", 4, "success", 0, 0),
        _rec("a", "s", 0, "collision", 9, 9),  # another method in B's run: ignored
    ]
    (row,) = paired_rows(a, "a", b, "b")
    assert row["n"] == 4 and row["n_both"] == 1 and (row["errors_a"], row["errors_b"]) == (1, 0)
    # McNemar of 1 vs 2 discordant pairs: 2 * (C(3,0) + C(3,1)) / 2^3 = 1
    assert (row["only_a"], row["only_b"]) == (1, 2) and row["mcnemar_p"] == 1.0
    assert row["sr_a"] == pytest.approx(2 / 4) and row["sr_b"] == pytest.approx(3 / 4)
    # zones over the episodes that ran: A's three, B's four (humans 10 each)
    assert row["intimate_a"] == pytest.approx(3 / 30) and row["personal_b"] == pytest.approx(11 / 40)
    assert row["intimate_both_a"] == pytest.approx(0.1) and row["intimate_both_b"] == pytest.approx(0.3)
    assert row["time_both_a"] == 30.0 and row["time_both_b"] == 36.0


def test_unpaired_runs_are_refused():
    with pytest.raises(CompareError, match="same --seed"):
        paired_rows([_rec("a", "s", 0, "success", 0, 0)], "a", [_rec("b", "s", 0, "success", 0, 0, seed=3)], "b")
    with pytest.raises(CompareError, match="method 'x'"):
        paired_rows([_rec("a", "s", 0, "success", 0, 0)], "x", [], "b")


def test_compare_cli(tmp_path, capsys):
    run = tmp_path / "run"
    run.mkdir()
    recs = [_rec(m, "s", e, "success" if (m == "a" or e % 2) else "collision", 1, 2) for m in "ab" for e in range(6)]
    (run / "episodes.jsonl").write_text("".join(json.dumps(r) + "\n" for r in recs))
    assert main(["compare", f"{run}:a", f"{run}:b"]) == 0
    out = capsys.readouterr().out
    assert "| s | 6 | 100 / 50 | 3 / 0 | 0.250 |" in out
    assert main(["compare", str(run), f"{run}:b"]) == 2  # two methods in the run: which one?
    err = capsys.readouterr().err
    assert "name one as" in err and len(err.strip().splitlines()) == 1
    assert main(["compare", f"{run}:zz", f"{run}:b"]) == 2
    assert "no episodes of method 'zz'" in capsys.readouterr().err
    assert main(["compare", str(tmp_path / "nope"), f"{run}:b"]) == 2
    assert "has no episodes.jsonl" in capsys.readouterr().err


def test_compare_pools_runs_of_several_seeds(tmp_path, capsys):
    runs = []
    for seed in (2, 3):  # one run per seed; in each, b fails episodes 0 and 1 of the 4
        run = tmp_path / f"s{seed}"
        run.mkdir()
        recs = [
            _rec(m, "s", e, "success" if (m == "a" or e > 1) else "collision", 1, 2, seed=seed)
            for m in "ab"
            for e in range(4)
        ]
        (run / "episodes.jsonl").write_text("".join(json.dumps(r) + "\n" for r in recs))
        runs.append(str(run))
    assert main(["compare", f"{','.join(runs)}:a", f"{','.join(runs)}:b"]) == 0
    # 8 pairs (the same episode numbers in both seeds stay distinct), 4 only a: p = 2 / 2^4
    assert "| s | 8 | 100 / 50 | 4 / 0 | 0.125 |" in capsys.readouterr().out


def test_paired_behaviour_fields_by_hand():
    def rec(method, episode, outcome, eff, stalls, mpc, filt, ms):
        r = _rec(method, "s", episode, outcome, 0, 0)
        r.update(path_efficiency=eff, stall_recoveries=stalls, n_fallbacks_mpc=mpc, n_fallbacks_filter=filt)
        r["decision_ms_median"] = ms
        return r

    a = [rec("a", 0, "success", 0.8, 1, 2, 6, 3.0), rec("a", 1, "success", 0.6, 0, 0, 2, 5.0),
         rec("a", 2, "collision", None, 3, 4, 1, 4.0)]  # fmt: skip
    b = [rec("b", 0, "success", 0.9, 0, 1, None, 2.0), rec("b", 1, "timeout", None, 2, 3, None, 2.5),
         rec("b", 2, "success", 0.7, None, 2, None, 9.0)]  # fmt: skip
    (row,) = paired_rows(a, "a", b, "b")
    assert row["efficiency_both_a"] == pytest.approx(0.8) and row["efficiency_both_b"] == pytest.approx(0.9)
    assert row["stalls_a"] == pytest.approx(4 / 3) and row["stalls_b"] == pytest.approx(2 / 3)
    assert row["fallbacks_mpc_a"] == pytest.approx(2.0) and row["fallbacks_mpc_b"] == pytest.approx(2.0)
    assert row["fallbacks_filter_a"] == pytest.approx(3.0) and row["fallbacks_filter_b"] is None
    assert (row["decision_ms_a"], row["decision_ms_b"]) == (4.0, 2.5)
