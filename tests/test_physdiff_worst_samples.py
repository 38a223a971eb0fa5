"""benchmarks/physdiff_worst_samples.py's table: the worst motions, their share and the successes' mean."""

from __future__ import annotations

import sys

import numpy as np
import pytest
from conftest import REPO

from warp_physdiff.metrics.physics import PhysicsMetrics

sys.path.insert(0, str(REPO / "benchmarks"))


def _metrics(pe, fl, sk):
    pe, fl, sk = (np.asarray(x, float) for x in (pe, fl, sk))
    n = len(pe)
    z = np.zeros(n)
    return PhysicsMetrics(penetrate=pe, floating=fl, skate=sk, phys_err=pe + fl + sk, float_all=fl,
                          flight_fraction=np.linspace(0, 0.5, n), contact_fraction=np.ones(n),
                          num_frames=np.full(n, 40), skate_touching=z)


def test_worst_rows_orders_by_phys_err_and_keeps_each_motions_fields():
    from physdiff_worst_samples import worst_rows

    m = _metrics([0.0, 0.5, 0.0, 0.1], [1.0, 30.0, 0.2, 4.0], [1.0, 20.0, 0.3, 1.0])
    ok = np.array([True, False, True, True])
    rows = worst_rows(m, ok, ["a", "b", "c", "d"], [10, 20, 30, 40], 2)
    assert [r["index"] for r in rows] == [1, 3]
    assert rows[0] == {"index": 1, "condition": "b", "frames": 20, "penetrate": 0.5, "float": 30.0, "skate": 20.0,
                       "phys_err": 50.5, "flight": pytest.approx(0.5 / 3), "ok": False}
    assert rows[1]["ok"] and rows[1]["condition"] == "d" and rows[1]["phys_err"] == pytest.approx(5.1)


def test_shares_sum_to_the_row_mean_and_the_successes_mean_drops_the_failures():
    from physdiff_worst_samples import mean_of_successes, shares, worst_rows

    rng = np.random.default_rng(3)
    m = _metrics(rng.uniform(0, 1, 9), rng.uniform(0, 5, 9), rng.uniform(0, 3, 9))
    ok = np.ones(9, bool)
    ok[[2, 7]] = False
    everything = worst_rows(m, ok, [str(i) for i in range(9)], list(range(9)), 9)
    total = shares(m, everything)
    mean = m.mean()
    for k in ("Penetrate", "Float", "Skate", "Phys-Err"):
        assert total[k] == pytest.approx(mean[k])
    top = shares(m, everything[:3])
    assert top["Phys-Err"] == pytest.approx(np.sort(m.phys_err)[-3:].sum() / 9)
    good = mean_of_successes(m, ok)
    assert good["Float"] == pytest.approx(np.mean(m.floating[ok]))
    assert good["Phys-Err"] == pytest.approx(np.mean(m.phys_err[ok]))
    assert np.isnan(mean_of_successes(m, np.zeros(9, bool))["Phys-Err"])


def test_worst_rows_names_the_field_of_bad_input():
    from physdiff_worst_samples import worst_rows

    m = _metrics([0.0, 1.0], [0.0, 1.0], [0.0, 1.0])
    with pytest.raises(ValueError, match="labels"):
        worst_rows(m, np.ones(2, bool), ["a"], [1, 2], 1)
    with pytest.raises(ValueError, match="k: expected at least 1"):
        worst_rows(m, np.ones(2, bool), ["a", "b"], [1, 2], 0)
