"""The rerun check: a cell holds within 2 std of its value before, a zero-std cell only unchanged."""

import pandas as pd

from reports.studies.rerun_check import compare


def _table(rows):
    return pd.DataFrame(
        [
            {
                "method": m,
                "dataset": "crowdnav",
                "metric": k,
                "mean": mean,
                "std": std,
                "n_seeds": 3,
                "values": "",
            }
            for m, k, mean, std in rows
        ]
    )


def test_verdicts_follow_the_before_std():
    before = _table(
        [
            ("Backbone", "ade", 0.20, 0.01),
            ("Backbone", "success_rate", 0.40, 0.01),
            ("DTPP", "collision_rate", 0.0, 0.0),
            ("DTPP", "jerk", 1.0, 0.1),
        ]
    )
    after = _table(
        [
            ("Backbone", "ade", 0.219, 0.001),
            ("Backbone", "success_rate", 0.43, 0.02),
            ("DTPP", "collision_rate", 0.001, 0.001),
            ("DTPP", "jerk", 9.0, 0.1),
        ]
    )
    rows = compare(before, after).set_index(["method", "metric"])
    assert len(rows) == 3  # only the three Table 1 metrics are compared
    assert rows.loc[("Backbone", "ade"), "within_2std"]
    assert not rows.loc[("Backbone", "success_rate"), "within_2std"]
    assert rows.loc[("Backbone", "success_rate"), "within_2std_wider"]  # 0.03 <= 2 x 0.02, the after std
    assert not rows.loc[("DTPP", "collision_rate"), "within_2std"]
    assert rows.loc[("DTPP", "collision_rate"), "within_2std_wider"]
