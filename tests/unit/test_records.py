"""Loading measured records: good files round-trip, every bad file gets a one-line error naming the place."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from narmax_ctrl.records import Record, RecordError, dataset_path, despike, load_records

N = 60
TS = 1e-3


def _signals(n: int = N, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    t = (np.arange(n) * TS).round(9)
    u = rng.uniform(-1.0, 1.0, n).round(6)
    y = rng.normal(size=n).round(6)
    return t, u, y


def _write_csv(path: Path, header: list[str], rows: list[list[object]]) -> Path:
    lines = [",".join(header)] + [",".join(str(v) for v in row) for row in rows]
    path.write_text("\n".join(lines) + "\n")
    return path


def _good_csv(tmp_path: Path, name: str = "rec.csv", header: tuple[str, str, str] = ("t", "u", "y")) -> Path:
    t, u, y = _signals()
    return _write_csv(tmp_path / name, list(header), [[a, b, c] for a, b, c in zip(t, u, y, strict=True)])


def _rows(path: Path) -> list[list[str]]:
    return [line.split(",") for line in path.read_text().splitlines()]


def _replace_cell(path: Path, row: int, col: int, value: str) -> Path:
    """Set data row `row` (1-based, after the header) in column `col` (0-based)."""
    lines = _rows(path)
    lines[row][col] = value
    path.write_text("\n".join(",".join(cells) for cells in lines) + "\n")
    return path


# --- good files ------------------------------------------------------------------------------------------------


def test_csv_round_trip(tmp_path: Path) -> None:
    _, u, y = _signals()
    (rec,) = load_records(_good_csv(tmp_path))
    assert isinstance(rec, Record)
    assert rec.name == "rec"
    assert rec.u.dtype == np.float64 and rec.y.dtype == np.float64
    np.testing.assert_array_equal(rec.u, u)
    np.testing.assert_array_equal(rec.y, y)
    assert rec.Ts == pytest.approx(TS, rel=1e-12)
    assert len(rec) == rec.n_samples == N
    assert not rec.u.flags.writeable


def test_default_names_and_explicit_columns(tmp_path: Path) -> None:
    t, u, y = _signals()
    path = _write_csv(
        tmp_path / "alt.csv",
        ["time", "input", "output", "vin"],
        [[a, b, c, 2 * b] for a, b, c in zip(t, u, y, strict=True)],
    )
    (rec,) = load_records(path)
    np.testing.assert_array_equal(rec.u, u)
    (rec2,) = load_records(path, columns={"u": "vin"})
    np.testing.assert_array_equal(rec2.u, 2 * u)


def test_ts_stated_without_time_column(tmp_path: Path) -> None:
    _, u, y = _signals()
    path = _write_csv(tmp_path / "no_t.csv", ["u", "y"], [[b, c] for b, c in zip(u, y, strict=True)])
    (rec,) = load_records(path, Ts=2e-4)
    assert rec.Ts == 2e-4


def test_ts_stated_and_agreeing_with_time_column(tmp_path: Path) -> None:
    (rec,) = load_records(_good_csv(tmp_path), Ts=TS * (1 + 1e-5))
    assert rec.Ts == TS * (1 + 1e-5)  # the stated value is kept when the file agrees


def test_blank_trailing_lines_are_ignored(tmp_path: Path) -> None:
    path = _good_csv(tmp_path)
    path.write_text(path.read_text() + "\n\n")
    assert load_records(path)[0].n_samples == N


def test_several_records_in_one_csv(tmp_path: Path) -> None:
    t, u, y = _signals(2 * N)
    rid = ["a"] * N + ["b"] * N
    tt = np.concatenate([t[:N], t[:N]])  # each experiment starts its clock at 0
    path = _write_csv(
        tmp_path / "multi.csv",
        ["experiment", "t", "u", "y"],
        [[r, a, b, c] for r, a, b, c in zip(rid, tt, u, y, strict=True)],
    )
    recs = load_records(path, record_column="experiment")
    assert [r.name for r in recs] == ["multi/a", "multi/b"]
    np.testing.assert_array_equal(recs[0].u, u[:N])
    np.testing.assert_array_equal(recs[1].y, y[N:])
    assert all(r.Ts == pytest.approx(TS) for r in recs)
    # the same through columns=
    assert len(load_records(path, columns={"record": "experiment"})) == 2


def test_records_are_never_joined_across_a_break(tmp_path: Path) -> None:
    t, u, y = _signals(3 * N)
    rid = ["a"] * N + ["b"] * N + ["a"] * N
    tt = np.concatenate([t[:N]] * 3)
    path = _write_csv(
        tmp_path / "m.csv", ["record", "t", "u", "y"], [[r, a, b, c] for r, a, b, c in zip(rid, tt, u, y, strict=True)]
    )
    recs = load_records(path, record_column="record")
    assert [r.name for r in recs] == ["m/a", "m/b", f"m/a@row{2 * N + 1}"]
    assert [r.n_samples for r in recs] == [N, N, N]
    np.testing.assert_array_equal(recs[2].u, u[2 * N :])


def test_multi_record_error_names_the_file_row(tmp_path: Path) -> None:
    t, u, y = _signals(2 * N)
    tt = np.concatenate([t[:N], t[:N]])
    tt[N + 10] = tt[N + 9] - TS  # time goes back inside record b, at data row N + 11 of the file
    rid = ["a"] * N + ["b"] * N
    path = _write_csv(
        tmp_path / "m.csv", ["record", "t", "u", "y"], [[r, a, b, c] for r, a, b, c in zip(rid, tt, u, y, strict=True)]
    )
    with pytest.raises(RecordError, match=rf"m\.csv \(record m/b\): row {N + 11}: time goes back"):
        load_records(path, record_column="record")


def test_list_of_files(tmp_path: Path) -> None:
    a = _good_csv(tmp_path, "a.csv")
    b = _good_csv(tmp_path, "b.csv")
    recs = load_records([a, str(b)])
    assert [r.name for r in recs] == ["a", "b"]


def test_npz_single_record(tmp_path: Path) -> None:
    t, u, y = _signals()
    path = tmp_path / "one.npz"
    np.savez(path, t=t, u=u, y=y)
    (rec,) = load_records(path)
    assert rec.name == "one"
    np.testing.assert_array_equal(rec.u, u)
    assert rec.Ts == pytest.approx(TS)


def test_npz_numbered_records_of_different_lengths(tmp_path: Path) -> None:
    _, u, y = _signals(3 * N)
    path = tmp_path / "many.npz"
    np.savez(path, u_0=u[:N], y_0=y[:N], u_1=u[N:], y_1=y[N:])
    recs = load_records(path, Ts=TS)
    assert [r.name for r in recs] == ["many/0", "many/1"]
    assert [r.n_samples for r in recs] == [N, 2 * N]
    np.testing.assert_array_equal(recs[1].y, y[N:])


def test_npz_errors(tmp_path: Path) -> None:
    _, u, y = _signals(2 * N)
    two_d = tmp_path / "two_d.npz"
    np.savez(two_d, u=u.reshape(2, N), y=y.reshape(2, N))
    with pytest.raises(RecordError, match=r"two_d\.npz: array 'u' has shape \(2, 60\); arrays must be 1-D"):
        load_records(two_d, Ts=TS)
    hole = tmp_path / "hole.npz"
    np.savez(hole, u_0=u[:N], y_0=y[:N], u_2=u[N:], y_2=y[N:])
    with pytest.raises(RecordError, match=r"hole\.npz: array 'u_2' does not follow"):
        load_records(hole, Ts=TS)
    nan = tmp_path / "nan.npz"
    bad = y[:N].copy()
    bad[4] = np.nan
    np.savez(nan, u=u[:N], y=bad)
    with pytest.raises(RecordError, match=r"nan\.npz: sample 5, array 'y': NaN"):
        load_records(nan, Ts=TS)
    missing = tmp_path / "missing.npz"
    np.savez(missing, a=u, b=y)
    with pytest.raises(RecordError, match=r"missing\.npz: no u array .*arrays there: 'a', 'b'"):
        load_records(missing, Ts=TS)
    garbage = tmp_path / "garbage.npz"
    garbage.write_bytes(b"not a zip file")
    with pytest.raises(RecordError, match=r"garbage\.npz: unreadable"):
        load_records(garbage, Ts=TS)


def test_shipped_buck_record() -> None:
    path = dataset_path("buck_id.csv")
    assert path.is_file()
    (rec,) = load_records(path)
    assert rec.n_samples == 1001
    assert rec.Ts == pytest.approx(1e-5, rel=1e-9)
    assert rec.name == "buck_id"
    assert 2.1 < rec.u.min() < rec.u.max() < 2.6


def test_dataset_path_unknown_name_lists_what_is_shipped() -> None:
    with pytest.raises(RecordError, match=r"no shipped data set 'nope\.csv'; shipped: .*buck_id\.csv"):
        dataset_path("nope.csv")


# --- errors: each one line, naming the file and the row or the column -------------------------------------------


def _one_line(exc: pytest.ExceptionInfo[RecordError]) -> str:
    text = str(exc.value)
    assert "\n" not in text
    return text


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(RecordError, match=r"absent\.csv: no such file") as exc:
        load_records(tmp_path / "absent.csv")
    _one_line(exc)


def test_empty_file(tmp_path: Path) -> None:
    path = tmp_path / "empty.csv"
    path.write_text("")
    with pytest.raises(RecordError, match=r"empty\.csv: empty file"):
        load_records(path)


def test_header_only(tmp_path: Path) -> None:
    path = tmp_path / "head.csv"
    path.write_text("t,u,y\n")
    with pytest.raises(RecordError, match=r"head\.csv: no data rows"):
        load_records(path)


def test_unreadable_file(tmp_path: Path) -> None:
    path = tmp_path / "binary.csv"
    path.write_bytes(b"t,u,y\n\xff\xfe\x00\x81,1,2\n")
    with pytest.raises(RecordError, match=r"binary\.csv: unreadable"):
        load_records(path)


def test_directory_and_unknown_type(tmp_path: Path) -> None:
    with pytest.raises(RecordError, match="not a file"):
        load_records(tmp_path)
    other = tmp_path / "rec.txt"
    other.write_text("t,u,y\n")
    with pytest.raises(RecordError, match=r"rec\.txt: unsupported file type '\.txt'"):
        load_records(other)


def test_named_column_absent_lists_the_columns(tmp_path: Path) -> None:
    with pytest.raises(RecordError, match=r"rec\.csv: column 'vout' \(y\) absent; columns there: 't', 'u', 'y'"):
        load_records(_good_csv(tmp_path), columns={"y": "vout"})


def test_default_column_absent(tmp_path: Path) -> None:
    path = _good_csv(tmp_path, header=("t", "a", "y"))
    with pytest.raises(
        RecordError, match=r"rec\.csv: no u column \(tried 'u' or 'input'.*columns there: 't', 'a', 'y'"
    ):
        load_records(path)


def test_record_column_absent(tmp_path: Path) -> None:
    with pytest.raises(RecordError, match=r"column 'run' \(record\) absent"):
        load_records(_good_csv(tmp_path), record_column="run")


def test_non_numeric_cell(tmp_path: Path) -> None:
    path = _replace_cell(_good_csv(tmp_path), 7, 2, "abc")
    with pytest.raises(RecordError, match=r"rec\.csv: row 7, column 'y': not a number \('abc'\)") as exc:
        load_records(path)
    _one_line(exc)


def test_empty_cell(tmp_path: Path) -> None:
    path = _replace_cell(_good_csv(tmp_path), 3, 1, "")
    with pytest.raises(RecordError, match=r"row 3, column 'u': empty cell"):
        load_records(path)


def test_short_row(tmp_path: Path) -> None:
    path = _good_csv(tmp_path)
    lines = path.read_text().splitlines()
    lines[5] = "0.004,1"
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(RecordError, match=r"row 5: 2 fields, the header has 3"):
        load_records(path)


@pytest.mark.parametrize(("text", "kind"), [("nan", "NaN"), ("inf", "infinite value"), ("-inf", "infinite value")])
def test_nan_and_inf(tmp_path: Path, text: str, kind: str) -> None:
    path = _replace_cell(_good_csv(tmp_path), 12, 1, text)
    with pytest.raises(RecordError, match=rf"rec\.csv: row 12, column 'u': {kind}"):
        load_records(path)


def test_too_few_samples(tmp_path: Path) -> None:
    with pytest.raises(RecordError, match=rf"rec\.csv: {N} samples, fewer than min_samples = 100"):
        load_records(_good_csv(tmp_path), min_samples=100)


def test_constant_input(tmp_path: Path) -> None:
    t, _, y = _signals()
    path = _write_csv(tmp_path / "c.csv", ["t", "u", "y"], [[a, 2.5, c] for a, c in zip(t, y, strict=True)])
    with pytest.raises(RecordError, match=r"c\.csv: column 'u' has the single value 2\.5: a constant input"):
        load_records(path)


def test_constant_output(tmp_path: Path) -> None:
    t, u, _ = _signals()
    path = _write_csv(tmp_path / "c.csv", ["t", "u", "y"], [[a, b, -1] for a, b in zip(t, u, strict=True)])
    with pytest.raises(RecordError, match=r"c\.csv: column 'y' has the single value -1: a constant output"):
        load_records(path)


def test_time_goes_back(tmp_path: Path) -> None:
    path = _replace_cell(_good_csv(tmp_path), 20, 0, "0.001")  # row 20 holds t = 0.019 normally
    with pytest.raises(RecordError, match=r"rec\.csv: row 20: time goes back from 0\.018 to 0\.001"):
        load_records(path)


def test_time_stands_still(tmp_path: Path) -> None:
    path = _replace_cell(_good_csv(tmp_path), 20, 0, "0.018")
    with pytest.raises(RecordError, match=r"row 20: time stands still"):
        load_records(path)


def test_gap(tmp_path: Path) -> None:
    t, u, y = _signals(N + 10)
    keep = np.r_[0:30, 40 : N + 10]  # samples 30..39 missing: data row 31 jumps from 0.029 to 0.04
    path = _write_csv(tmp_path / "gap.csv", ["t", "u", "y"], [[t[i], u[i], y[i]] for i in keep])
    with pytest.raises(RecordError, match=r"gap\.csv: gap at row 31: t jumps from 0\.029 to 0\.04"):
        load_records(path)


def test_non_uniform_time(tmp_path: Path) -> None:
    path = _replace_cell(_good_csv(tmp_path), 20, 0, "0.01905")  # 5 % late: neither a gap nor uniform
    with pytest.raises(RecordError, match=r"rec\.csv: row 20: time step .* not uniform"):
        load_records(path)


def test_stated_ts_disagrees_with_time_column(tmp_path: Path) -> None:
    with pytest.raises(RecordError, match=r"rec\.csv: stated Ts = 0\.002 disagrees with the time column 't'"):
        load_records(_good_csv(tmp_path), Ts=2e-3)


def test_no_period_at_all(tmp_path: Path) -> None:
    _, u, y = _signals()
    path = _write_csv(tmp_path / "no_t.csv", ["u", "y"], [[b, c] for b, c in zip(u, y, strict=True)])
    with pytest.raises(RecordError, match=r"no_t\.csv: no time column .* state the sampling period with Ts="):
        load_records(path)


def test_bad_arguments(tmp_path: Path) -> None:
    path = _good_csv(tmp_path)
    with pytest.raises(ValueError, match="unknown roles"):
        load_records(path, columns={"x": "u"})
    with pytest.raises(ValueError, match="Ts must be a positive number"):
        load_records(path, Ts=-1.0)
    with pytest.raises(ValueError, match="disagree"):
        load_records(path, columns={"record": "a"}, record_column="b")
    with pytest.raises(ValueError, match="no file given"):
        load_records([])


# -- despike ---------------------------------------------------------------------------------------------------
def test_despike_replaces_single_sample_spikes_by_the_median_of_three() -> None:
    y = np.array([14.4, 14.4, 13.2, 14.4, 14.6, 14.6, 15.8, 14.8, 14.8])
    clean, spikes = despike(y, 0.5)
    assert spikes.tolist() == [2, 6]
    assert clean.tolist() == [14.4, 14.4, 14.4, 14.4, 14.6, 14.6, 14.8, 14.8, 14.8]
    assert despike(y, 1.1)[1].tolist() == [2]  # 1.2 V away from its median; the other 1.0 V
    assert y[2] == 13.2  # the input is not changed


def test_despike_leaves_monotone_stretches_plateaus_and_ends_alone() -> None:
    """The median of three moves a sample only at a one-sample peak or trough: a monotone record, however
    steep its steps, and a spike two samples wide come back unchanged; so do the first and last samples."""
    rng = np.random.default_rng(3)
    steps = np.cumsum(rng.exponential(5.0, 200))
    for y in (steps, -steps, np.array([0.0, 0.0, 9.0, 9.0, 0.0, 0.0]), np.array([9.0, 0.0, 0.0, 0.0, 9.0])):
        clean, spikes = despike(y, 1e-6)
        assert spikes.size == 0 and np.array_equal(clean, y)


def test_despike_agrees_with_a_direct_median_of_three_on_random_records() -> None:
    """Every replaced sample takes the median of its cleaned left neighbour, itself and its right
    neighbour, and lay beyond the threshold from it; every other sample is unchanged; no spike is left."""
    rng = np.random.default_rng(0)
    y = rng.normal(size=500).round(1)
    y[rng.choice(np.arange(1, 499), 40, replace=False)] += rng.choice([-4.0, 4.0], 40)
    clean, spikes = despike(y, 1.5)
    assert spikes.size > 20
    for k in range(1, len(y) - 1):
        m = float(np.median([clean[k - 1], y[k], y[k + 1]]))
        if k in spikes:
            assert clean[k] == m and abs(y[k] - m) > 1.5
        else:
            assert clean[k] == y[k] and abs(y[k] - m) <= 1.5
    assert clean[0] == y[0] and clean[-1] == y[-1]
    assert despike(clean, 1.5)[1].size == 0


def test_despike_before_a_sample_leaves_the_rest_as_measured() -> None:
    y = np.array([0.0, 5.0, 0.0, 0.0, 5.0, 0.0, 5.0, 0.0])
    clean, spikes = despike(y, 1.0, end=4)
    assert spikes.tolist() == [1] and clean.tolist() == [0.0, 0.0, 0.0, 0.0, 5.0, 0.0, 5.0, 0.0]
    assert despike(y, 1.0, end=0)[1].size == 0 and despike(y, 1.0, end=100)[1].tolist() == [1, 4, 6]


def test_despike_removes_alternating_spikes() -> None:
    clean, spikes = despike(np.array([0.0, 5.0, 0.0, 5.0, 0.0, 5.0, 0.0]), 1.0)
    assert spikes.tolist() == [1, 3, 5] and not clean.any()


@pytest.mark.parametrize("threshold", [0.0, -1.0, float("nan"), float("inf")])
def test_despike_refuses_a_threshold_that_is_not_a_positive_number(threshold: float) -> None:
    with pytest.raises(ValueError, match="positive number"):
        despike(np.zeros(5), threshold)
