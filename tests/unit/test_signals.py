import numpy as np
import pytest

from narmax_ctrl.signals import Sine, Step, Tabulated


def test_paper_sine():
    r = Sine()  # 12 sin(30 t)
    t = np.array([0.0, np.pi / 60, np.pi / 30])
    assert r(t) == pytest.approx([0.0, 12.0, 0.0], abs=1e-12)
    assert r.period == pytest.approx(2 * np.pi / 30)


def test_offset_sine_and_step():
    assert Sine(4.0, 30.0, 12.0)(np.array([np.pi / 60]))[0] == pytest.approx(16.0)
    s = Step(initial=1.0, final=5.0, time=0.2)
    assert s(np.array([0.1, 0.2, 0.3])) == pytest.approx([1.0, 5.0, 5.0])
    assert s.period is None


@pytest.mark.parametrize("header,sep", [("t,r\n", ","), ("", ","), ("# t r\n", " ")])
def test_tabulated_from_csv(tmp_path, header, sep):
    path = tmp_path / "ref.csv"
    path.write_text(header + f"0{sep}0\n1{sep}10\n2{sep}10\n")
    r = Tabulated.from_csv(path)
    assert r(np.array([0.5, 1.5, 3.0])) == pytest.approx([5.0, 10.0, 10.0])


def test_tabulated_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="reference file not found"):
        Tabulated.from_csv(tmp_path / "missing.csv")
    with pytest.raises(ValueError, match="increase"):
        Tabulated([0.0, 0.0], [1.0, 2.0])
    with pytest.raises(ValueError, match="finite"):
        Tabulated([0.0, 1.0], [1.0, np.nan])
