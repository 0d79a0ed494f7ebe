"""Measured records at the edges of float64: magnitudes whose squares overflow or underflow, a single corrupt
cell, time columns of every dtype, .npz headers that lie about their size. Each is refused with one line naming
the file and the row and column (or array and sample) at fault, or read with the right period; a model that is
not finite is never saved as a result."""

import io
import zipfile

import numpy as np
import pytest
import torch
from support import cli

from narmax_ctrl.config import ConfigError
from narmax_ctrl.offline.plant_model import _check_finite_model
from narmax_ctrl.records import RecordError, load_records

N = 300
K = np.arange(N)
U = np.sin(0.3 * K) + 0.5 * np.sin(0.07 * K)
Y = 2.0 + np.cos(0.2 * K)


def csv_file(path, u=U, y=Y, t=K * 1e-4, cell=None):
    """A CSV record; `cell=(row, column, text)` writes one cell as given (row 1 is the first data row)."""
    cols = {"t": [repr(v) for v in t.tolist()], "u": [repr(v) for v in u.tolist()], "y": [repr(v) for v in y.tolist()]}
    if cell is not None:
        cols[cell[1]][cell[0] - 1] = cell[2]
    path.write_text("t,u,y\n" + "\n".join(",".join(r) for r in zip(*cols.values(), strict=True)) + "\n")
    return path


# (what is written, the message): each refused naming the file and where
CSV_REFUSED = [
    (dict(u=U * 1e299, y=Y * 1e299), "row 2, column 'u': 3.30492e+298 is beyond +/-1e+30"),  # (a NaN model, exit 0)
    (dict(y=-Y * 1e200), "row 1, column 'y': -3e+200 is beyond +/-1e+30"),
    (dict(u=U * 1e32), "row 2, column 'u': 3.30492e+31 is beyond +/-1e+30"),  # a square would not overflow
    (dict(cell=(101, "y", "1e308")), "row 101, column 'y': 1e+308 is beyond"),  # (it named model.S_u and S_y)
    (dict(cell=(7, "u", "-1.5e150")), "row 7, column 'u': -1.5e+150 is beyond"),
    (dict(cell=(250, "y", "3e12")), "row 250, column 'y': 3e+12 lies more than 1e+06 times the column's central"),
    (dict(cell=(2, "u", "-4e9")), "row 2, column 'u': -4e+09 lies more than 1e+06 times"),
    (dict(u=U * 1e-301, y=Y * 1e-301), "column 'u' spans only"),  # (an IndexError in offline/structure.py)
    (dict(y=Y * 1e-35), "column 'y' spans only"),
    (dict(t=K * 1e-40), "the period 1e-40 s lies outside [1e-30, 1e+30] s"),
    (dict(t=1e200 + K * 1e190), "row 1, column 't': 1e+200 is beyond +/-1e+30"),
]


@pytest.mark.parametrize("write,message", CSV_REFUSED)
def test_extreme_csv_values_are_refused_where_they_are(tmp_path, write, message):
    path = csv_file(tmp_path / "r.csv", **write)
    with pytest.raises(RecordError) as exc:
        load_records(path)
    assert str(exc.value).startswith(str(path)) and message in str(exc.value), str(exc.value)
    assert "\n" not in str(exc.value)


@pytest.mark.parametrize("scale", [1e-25, 1e-3, 1e3, 1e25])
def test_large_and_small_but_representable_values_are_read(tmp_path, scale):
    (rec,) = load_records(csv_file(tmp_path / "r.csv", u=U * scale, y=Y * scale))
    assert rec.Ts == pytest.approx(1e-4) and rec.y[1] == pytest.approx(Y[1] * scale)


def test_a_spike_within_a_measurement_range_is_not_an_outlier(tmp_path):
    (rec,) = load_records(csv_file(tmp_path / "r.csv", cell=(50, "y", "900")))  # 300 x the range: a real spike
    assert rec.y[49] == 900


# -- time columns of an .npz ---------------------------------------------------------------------------------
TIMES = [  # (time array, the period it gives)
    ((K * 10).astype("timedelta64[us]"), 1e-5),  # (read as 10 s per sample: the count of its unit)
    ((K * 250).astype("timedelta64[ns]"), 2.5e-7),
    (np.datetime64("2024-05-01T12:00:00", "ms") + (K * 2).astype("timedelta64[ms]"), 2e-3),
    (np.datetime64("2024-05-01", "s") + K.astype("timedelta64[s]"), 1.0),
    (K.astype(np.int64) * 3, 3.0),
    (K.astype(np.uint16), 1.0),
    (K.astype(np.float32) * np.float32(0.5), 0.5),
    ((K * 0.25).astype(np.float16), 0.25),  # exact in float16
]


@pytest.mark.parametrize("t,Ts", TIMES, ids=lambda v: str(getattr(v, "dtype", v)))
def test_npz_time_arrays_of_any_dtype_give_seconds(tmp_path, t, Ts):
    np.savez(tmp_path / "r.npz", t=t, u=U, y=Y)
    (rec,) = load_records(tmp_path / "r.npz")
    assert rec.Ts == pytest.approx(Ts, rel=1e-12)


TIME_REFUSED = [
    (K % 2 == 0, "array 't': not a time (dtype bool)"),
    (np.array([str(v) for v in K]), "array 't': not a time (dtype <U3)"),
    (K + 0.5j, "array 't': not a time (dtype complex128)"),
    (np.where(K == 40, np.timedelta64("NaT"), K.astype("timedelta64[ms]")), "sample 41, array 't': NaT"),
    ((K * 1e-5).astype(np.float16), "the time column is not uniform"),  # float16 cannot hold 10 us steps
    (K.astype(np.int8), "time goes back"),  # 300 samples wrap around in int8
]


@pytest.mark.parametrize("t,message", TIME_REFUSED, ids=lambda v: str(getattr(v, "dtype", v)))
def test_npz_time_arrays_that_are_no_time_are_refused(tmp_path, t, message):
    np.savez(tmp_path / "r.npz", t=t, u=U, y=Y)
    with pytest.raises(RecordError) as exc:
        load_records(tmp_path / "r.npz")
    assert message in str(exc.value), str(exc.value)


# -- .npz headers that lie ---------------------------------------------------------------------------------
def _npy(a, shape=None):
    """The .npy bytes of `a`, the header's shape replaced by `shape` (the same header length)."""
    b = io.BytesIO()
    np.save(b, a)
    raw = b.getvalue()
    if shape is None:
        return raw
    old = f"'shape': {a.shape!r}".encode()
    new = f"'shape': {shape!r}".encode()
    head_len = int.from_bytes(raw[8:10], "little")
    header = raw[10 : 10 + head_len].replace(old, new).rstrip(b" \n")
    header = header + b" " * (head_len - len(header) - 1) + b"\n"
    return raw[:8] + head_len.to_bytes(2, "little") + header + raw[10 + head_len :]


@pytest.mark.parametrize("shape", [(10**12,), (N + 1,), (10**6, 10**6), (2**62,)])  # (a 7 TiB allocation)
@pytest.mark.parametrize("compress", [zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED])
def test_an_npz_header_claiming_more_than_its_member_holds_is_refused(tmp_path, shape, compress):
    path = tmp_path / "r.npz"
    with zipfile.ZipFile(path, "w", compression=compress) as z:
        z.writestr("u.npy", _npy(U, shape))
        z.writestr("y.npy", _npy(Y))
    with pytest.raises(RecordError) as exc:
        load_records(path, Ts=1e-4)
    assert f"member 'u.npy' claims shape {shape}" in str(exc.value) and "corrupt or truncated" in str(exc.value)


def test_a_compressed_npz_is_read(tmp_path):
    np.savez_compressed(tmp_path / "r.npz", u=U, y=Y, t=K * 1e-3)
    assert load_records(tmp_path / "r.npz")[0].Ts == pytest.approx(1e-3)


# -- through the commands: refused before any work, nothing saved -----------------------------------------------
@pytest.mark.parametrize("write,message", [CSV_REFUSED[0], CSV_REFUSED[3], CSV_REFUSED[7]])
def test_train_offline_refuses_an_extreme_record(tmp_path, write, message):
    path = csv_file(tmp_path / "r.csv", **write)
    p = cli("train-offline", f"offline.data.path={path}", f"hydra.run.dir={tmp_path / 'run'}", cwd=tmp_path)
    out = p.stdout + p.stderr
    assert p.returncode == 2 and "Traceback" not in out, out
    assert len([ln for ln in out.splitlines() if message in ln]) == 1, out
    assert not list((tmp_path / "run").glob("*.pt")) and not (tmp_path / "run" / "metrics.json").exists()


@pytest.mark.parametrize("bad", [float("nan"), float("inf")])
def test_a_model_that_is_not_finite_is_no_result(bad):
    model = torch.nn.Linear(3, 1)
    with pytest.raises(ConfigError, match="not finite"):
        _check_finite_model(model, {"one_step_nrmse": bad})
    with torch.no_grad():
        model.weight[0, 1] = bad
    with pytest.raises(ConfigError, match=r"coefficient weight\): nothing saved"):
        _check_finite_model(model, {"one_step_nrmse": 0.1})
    _check_finite_model(torch.nn.Linear(3, 1), {"one_step_nrmse": 0.1})  # a finite one passes
