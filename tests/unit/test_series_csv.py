"""The run's CSV series text, against pandas' own writer and reader."""

import io

import numpy as np
import pandas as pd

from granimpact.io.runfile import series_csv


def _series():
    rng = np.random.default_rng(7)
    n = 400
    return {
        "t": np.arange(n) * 0.02,
        "z": rng.normal(size=n) * 1e-7,  # exponents in the %g switch-over region
        "fx": np.r_[np.nan, rng.normal(size=n - 1) * 1e5],
        "fy": np.r_[-0.0, np.inf, -np.inf, np.nan, rng.integers(-5, 5, n - 4).astype(float)],
        "fx_tip": np.r_[1.0 / 3.0, 123456789.0123, 1e-300, rng.normal(size=n - 3)],
    }


def test_series_csv_is_what_pandas_writes_with_the_same_format():
    # pandas' to_csv(float_format="%.10g") is the writer this text must match byte for byte
    # (NaN as an empty field, -0 kept, inf spelled out)
    ser = _series()
    cols = list(ser)
    buf = io.StringIO()
    pd.DataFrame(ser).to_csv(buf, index=False, float_format="%.10g", lineterminator="\n")
    assert series_csv(ser, cols) == buf.getvalue()


def test_series_csv_reads_back_within_ten_digits():
    ser = _series()
    back = pd.read_csv(io.StringIO(series_csv(ser, list(ser))))
    assert list(back.columns) == list(ser)
    for k, v in ser.items():
        # 10 significant digits: a relative error of at most 5e-10 per value
        np.testing.assert_allclose(back[k].to_numpy(), v, rtol=5e-10, atol=0.0, equal_nan=True)
