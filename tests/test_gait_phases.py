"""benchmarks/gait_phases.py: its record on a hand-made trot, its refusal to overwrite, and one
short C MuJoCo run of the shipped policy."""

import json
import os

import numpy as np
import pytest

from benchmarks import gait_phases
from egait import policies


def trot(strides=8, period=20, stance=10):
    """FR+RL stance for the first half of each 20-sample stride, FL+RR for the second."""
    c = np.zeros((strides * period, 4), bool)
    for k in range(strides):
        c[k * period:k * period + stance, [0, 3]] = True
        c[k * period + stance:(k + 1) * period, [1, 2]] = True
    return c


def test_analyse_run_and_table_of_a_hand_made_trot():
    row = gait_phases.analyse_run(1.0, trot(), 0.02, 0.98, False)
    assert row["classify"]["label"] == "trot" and row["hildebrand"]["label"] == "trot"
    np.testing.assert_allclose(row["hildebrand"]["phase"], [0.0, 0.5, 0.5, 0.0])
    np.testing.assert_allclose(row["hildebrand"]["duty_factor"], 0.5)
    assert row["hildebrand"]["stride_period_s"] == pytest.approx(0.4)
    text = gait_phases.table([{"policy": "p", "alpha": 0.0, "speeds": [row]}])
    assert "0.50±0.00, 0.50±0.00, 0.00±0.00" in text and "trot / trot" in text and " 2.50 " in text
    json.dumps(row)  # JSON values only


def test_refuses_an_existing_output(tmp_path, capsys):
    out = tmp_path / "out.json"
    out.write_text("mine")
    with pytest.raises(SystemExit):
        gait_phases.main(["no-such-policy", "--json", str(out)])
    assert "--json" in capsys.readouterr().err and out.read_text() == "mine"


def test_one_short_run_of_the_shipped_policy(tmp_path):
    out = tmp_path / "g.json"
    onnx = policies.onnx_path("go1_flat")
    assert gait_phases.main([onnx, "--json", str(out), "--speeds", "1.0", "--seconds", "4", "--settle", "1"]) == 0
    record = json.loads(out.read_text())
    assert record["benchmark"] == "gait_phases" and "versions" in record and "device" in record
    (row,) = record["policies"][0]["speeds"]
    assert row["command_vx"] == 1.0 and row["analysed_s"] == pytest.approx(3.0)
    assert row["hildebrand"]["label"] and row["classify"]["label"]
    assert os.listdir(tmp_path) == ["g.json"]
