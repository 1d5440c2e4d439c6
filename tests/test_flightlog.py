import csv

import numpy as np
import pytest

from sim.flightlog import (
    COLUMNS,
    FlightLog,
    FlightLogRecorder,
    FlipEvent,
    read_csv,
    synthetic_flip_log,
    write_csv,
)

EXPECTED_COLUMNS = [
    "t_s",
    "px",
    "py",
    "pz",
    "vx",
    "vy",
    "vz",
    "qw",
    "qx",
    "qy",
    "qz",
    "wx",
    "wy",
    "wz",
    "m1",
    "m2",
    "m3",
    "m4",
    "m1_cmd",
    "m2_cmd",
    "m3_cmd",
    "m4_cmd",
    "mode",
    "eso_x",
    "eso_y",
    "eso_z",
]


def _tick(rec, k):
    t = 0.002 * k
    rec.append(
        t,
        [k, 2 * k, 3 * k],
        [0.1, 0.2, 0.3],
        [1, 0, 0, 0],
        [k % 7, -1, 2],
        [100 + k, -200, 300, -400],
        [1, 2, 3, 4],
        k % 2,
        [5, 6, 7 + k],
    )


def test_columns_exact():
    assert list(COLUMNS) == EXPECTED_COLUMNS


def test_recorder_grows_by_doubling_and_keeps_values():
    rec = FlightLogRecorder(capacity=3)
    caps = set()
    for k in range(1000):
        _tick(rec, k)
        caps.add(rec.capacity)
    assert caps == {3 * 2**i for i in range(10)}  # 3, 6, ..., 768, 1536
    log = rec.finish()
    assert len(log) == 1000 and log.data.shape == (1000, 26)
    k = np.arange(1000)
    assert np.allclose(log.t, 0.002 * k)
    assert np.array_equal(log.pos, np.column_stack([k, 2 * k, 3 * k]))
    assert np.array_equal(log["pz"], 3 * k) and np.array_equal(log.pz, 3 * k)
    assert np.array_equal(log["m1"], 100 + k) and np.array_equal(log["m4_cmd"], np.full(1000, 4))
    assert np.array_equal(log.mode, k % 2) and log.mode.dtype.kind == "i"
    assert np.array_equal(log["eso_z"], 7 + k)
    assert np.array_equal(log.omega[:, 0], k % 7)
    assert log.dt_s == pytest.approx(0.002)


def test_recorder_events_and_finish_is_a_copy():
    rec = FlightLogRecorder(w_max_rad_s=1750.0, meta={"scenario": "x"})
    for k in range(10):
        _tick(rec, k)
    rec.add_flip(0.004, "command")
    rec.set_disturbance_onset(0.01)
    first = rec.finish()
    for k in range(10, 20):
        _tick(rec, k)
    rec.add_flip(0.002, "disturbance")
    second = rec.finish()
    assert len(first) == 10 and len(second) == 20
    assert first.flips == (FlipEvent(0.004, "command"),)
    assert [e.cause for e in second.flips] == ["disturbance", "command"]  # sorted by time
    assert first.disturbance_onset_s == 0.01 and first.w_max_rad_s == 1750.0
    assert first.meta == {"scenario": "x"}
    assert second.commanded_flips() == [FlipEvent(0.004, "command")]


def test_recorder_rejects_bad_input():
    rec = FlightLogRecorder()
    _tick(rec, 5)
    with pytest.raises(ValueError):
        _tick(rec, 4)  # time going backwards
    with pytest.raises(ValueError):
        rec.append(1.0, [0] * 3, [0] * 3, [1, 0, 0, 0], [0] * 3, [0] * 4, [0] * 4, 2, [0] * 3)
    with pytest.raises(ValueError):
        rec.add_flip(1.0, "gust")
    with pytest.raises(ValueError):
        FlightLog(np.zeros((3, 25)))


def test_append_row_matches_append():
    a, b = FlightLogRecorder(), FlightLogRecorder()
    for k in range(5):
        _tick(a, k)
    log_a = a.finish()
    for row in log_a.data:
        b.append_row(row)
    assert np.array_equal(b.finish().data, log_a.data)


def test_csv_round_trip_exact(tmp_path):
    log = synthetic_flip_log((0.3,), duration_s=1.0)
    rng = np.random.default_rng(1)
    data = log.data.copy()
    data[:, 1:4] += rng.normal(size=(len(log), 3)) * 1e-3  # non-round numbers
    log = FlightLog(
        data,
        flips=log.flips + (FlipEvent(0.7, "disturbance"),),
        disturbance_onset_s=0.65,
        w_max_rad_s=1750.0,
        meta={"scenario": "s", "seed": 3},
    )
    p = write_csv(log, tmp_path / "sub" / "run.csv")
    back = read_csv(p)
    assert np.array_equal(back.data, log.data)
    assert back.flips == log.flips
    assert back.disturbance_onset_s == 0.65 and back.w_max_rad_s == 1750.0
    assert dict(back.meta) == {"scenario": "s", "seed": 3}
    # the file is a plain CSV that the stdlib reader understands (after the comment line)
    with open(p) as f:
        assert f.readline().startswith("#")
        rows = list(csv.reader(f))
    assert rows[0] == EXPECTED_COLUMNS
    assert len(rows) == len(log) + 1
    assert float(rows[5][EXPECTED_COLUMNS.index("pz")]) == log["pz"][4]


def test_csv_rejects_foreign_file(tmp_path):
    p = tmp_path / "x.csv"
    p.write_text("a,b\n1,2\n")
    with pytest.raises(ValueError):
        read_csv(p)


def test_csv_empty_log(tmp_path):
    p = write_csv(FlightLog(np.empty((0, 26))), tmp_path / "e.csv")
    assert len(read_csv(p)) == 0
