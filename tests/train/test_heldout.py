"""The held-out results file of a run (``train.heldout``): written and read back, NaN written as
null (JSON has no NaN), files from before the format key still read, bad files a clear error."""

import json

import pytest

from reconfig.core.io import FormatError
from train.heldout import HELDOUT_FILE, HELDOUT_FORMAT, load_heldout, save_heldout


def test_round_trip_and_nan_as_null(tmp_path):
    assert load_heldout(tmp_path) is None
    summary = {"tasks": 4, "success_rate": 0.0, "mean_moves": float("nan")}
    path = save_heldout(tmp_path, "suites/h.json", summary)
    assert path == tmp_path / HELDOUT_FILE
    assert json.loads(path.read_text()) == {"format": HELDOUT_FORMAT, "suite": "suites/h.json", "tasks": 4,
                                            "success_rate": 0.0, "mean_moves": None}
    assert load_heldout(tmp_path)["mean_moves"] is None


def test_files_without_format_key_still_read(tmp_path):
    (tmp_path / HELDOUT_FILE).write_text(json.dumps({"suite": "s.json", "tasks": 2, "success_rate": 0.5,
                                                     "mean_moves": 3.0, "gap": 0.1}))
    assert load_heldout(tmp_path)["gap"] == 0.1


@pytest.mark.parametrize("data,field", [
    ({"format": "reconfig-heldout/2"}, "format"),
    ({"tasks": 2, "success_rate": 0.5, "mean_moves": 3.0}, "suite"),
    ({"suite": "s", "tasks": -1, "success_rate": 0.5, "mean_moves": 3.0}, "tasks"),
    ({"suite": "s", "tasks": 2, "success_rate": 1.5, "mean_moves": 3.0}, "success_rate"),
    ({"suite": "s", "tasks": 2, "success_rate": 0.5, "mean_moves": "3"}, "mean_moves"),
])
def test_bad_files_name_the_field(tmp_path, data, field):
    (tmp_path / HELDOUT_FILE).write_text(json.dumps(data))
    with pytest.raises(FormatError, match=f"heldout.json: {field}"):
        load_heldout(tmp_path)

