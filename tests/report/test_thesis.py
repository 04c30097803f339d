"""The thesis reproduction: every printed number is in the discrepancy table, with a reason."""

from pathlib import Path

import numpy as np
import pytest
import yaml

from workbench.cli import main
from workbench.report.thesis import agrees, implied_state_matrix

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def reproduction(tmp_path_factory):
    out = tmp_path_factory.mktemp("thesis")
    assert main(["reproduce", "--studies", str(ROOT / "studies" / "thesis"), "--out", str(out), "--quiet"]) == 0
    return out


def test_discrepancy_table_covers_every_printed_result(reproduction):
    import json

    rows = {r["id"]: r for r in json.loads((reproduction / "discrepancies.json").read_text())}
    printed = yaml.safe_load((ROOT / "studies" / "thesis" / "printed.yaml").read_text())
    expected = {f"open_loop_pole_{i + 1}" for i in range(len(printed["open_loop_poles"]["values"]))}
    expected |= {f"ctrb_R{i}{j}" for i in range(1, 5) for j in range(1, 5)} | {"ctrb_rank"}
    expected |= {f"K_first_{i}" for i in range(1, 6)} | {f"K_improved_{i}" for i in range(1, 6)}
    expected |= {f"Q_first_{i}{i}" for i in range(1, 6)} | {"R_first", "R_improved"}
    expected |= {"com_limit", "friction_torque"}
    expected |= {f"table71_{rate}_{m}" for rate, entry in printed["table_7_1"]["rows"].items() for m in entry}
    expected |= {"mass_trend", "com_trend", "slope_trend", "trapezoid_requirements"}
    assert expected <= set(rows)
    for row in rows.values():
        assert row["verdict"] in ("agrees", "differs", "not checkable")
        if row["verdict"] != "agrees":
            assert len(row["reason"]) > 40, row["id"]  # every difference carries its reason
    # Facts the reasons rest on (the independent Table 3.2 derivation in tests/problems.py).
    assert rows["open_loop_pole_4"]["workbench"] == "4.66235"
    assert rows["ctrb_rank"]["verdict"] == "agrees"
    assert rows["Q_first_22"]["verdict"] == "agrees" and rows["R_first"]["verdict"] == "agrees"
    assert rows["K_first_5"]["workbench"] == "-30"  # |K_z| = sqrt(Q_zz / R) = sqrt(900)
    assert "R = 0.1" in rows["K_first_1"]["reason"]
    assert "identity" in rows["ctrb_R22"]["reason"]
    html = (reproduction / "report.html").read_text()
    assert "Discrepancy table" in html and "https://" not in html


def test_implied_state_matrix_recovers_a_known_plant():
    # A planar-structured A and B: the controllability matrix determines the free entries.
    A = np.array([[0, 0, 1, 0], [0, 0, 0, 1], [0, -7.0, -0.5, 0.4], [0, 21.0, 0.3, -0.2]])
    B = np.array([[0.0], [0.0], [1.9], [-0.33]])
    R = np.hstack([np.linalg.matrix_power(A, k) @ B for k in range(4)])
    assert np.allclose(implied_state_matrix(R), A, atol=1e-9)


def test_agreement_rule():
    assert agrees(4.19, 4.2, 1) and not agrees(4.3, 4.2, 1)
    assert agrees(-2.0665 * 1.019, -2.0665) and not agrees(-2.0665 * 1.03, -2.0665)
    assert agrees(0.0, 0.0)
