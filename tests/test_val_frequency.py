"""The val-frequency study keeps what ModelCheckpoint(mode="max") would: the first strict maximum among the
checks that frequency makes."""

import pandas as pd

from reports.studies.val_frequency import kept


def test_kept_is_the_first_maximum_among_that_frequencys_checks():
    rows = pd.DataFrame({"epoch": [24, 49, 74, 99], "val/objective": [0.5, 0.3, 0.9, 0.3]})
    assert int(kept(rows, 25).epoch) == 74
    assert int(kept(rows, 50).epoch) == 49  # 49 and 99 tie: the earlier stays, as a strict ">" keeps it
    assert kept(rows, 200) is None
