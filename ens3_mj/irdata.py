"""The measured Khepera II IR curves (data/khepera2_ir_measured.json) and what the model takes
from them.

The file holds 24 curves: one real Khepera II, 8 sensors, 3 calibration days, the reading with
the sensor 0, 10, ..., 90 mm from a flat wall (public repository nihakue/pykhepera, file
distance_calibration.data). `analyse()` derives every number of `ir_model: measured` from it
(tests/test_ir.py checks that the constants in `ens3_mj.sensors` match):

  * floor f (per curve) = mean reading at 60..90 mm, where the curves are flat within noise;
  * nominal response R(d) = A / (1 + d / d0) * exp(-d / lam), least squares to the median over
    the 24 curves of (reading - f) at 0..60 mm;
  * gain g (per curve) = least-squares scale of (reading - f) onto R at 10..40 mm (0 mm is
    saturated at 1020 on most sensors, beyond 40 mm the signal is within noise);
  * heterogeneity: two-way (sensor x day) analysis of variance of log f and of log g: a sensor
    effect (differs from sensor to sensor, stays from day to day), a day effect common to all
    sensors of the robot (day 3 read about 20 % higher on every sensor) and a residual
    sensor-by-day term; each is reported as a standard deviation;
  * per-reading noise: the data hold one reading per point, so it is bounded, not measured:
    the scatter of a curve's flat tail (60..90 mm) about its own mean (median over curves of
    the standard deviation) bounds the additive part, and the residual of floor + gain * R at
    10 mm (where placement errors matter least relative to the signal) bounds the relative
    part; the day-to-day scatter of one sensor's reading at one distance (8..35 counts,
    `day_scatter`) bounds both from above.

Found (2026-12-15): A = 931.5, d0 = 4.95 mm, lam = 23.12 mm (rms 0.6, max 1.3 counts at
0..60 mm); floors: median 64, log sd 0.43 (sensor), 0.16 (day), 0.19 (sensor x day) (a
log-normal spread gives p05/p50/p95 of 28/64/144 counts against the data's 31/63/141, a normal
one 12/71/130); log-gain sd
0.16 (sensor), 0.17 (day), 0.10 (sensor x day); tail scatter 4.9 counts; relative residual
at 10 mm 1.6 %. With three days the day terms rest on three values each: rough.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .paths import data_dir

MEASURED_FILE = "khepera2_ir_measured.json"
DISTANCES_MM = np.arange(0.0, 100.0, 10.0)


@lru_cache(maxsize=1)
def measured_curves() -> dict[int, np.ndarray]:
    """Calibration day -> (8, 10) readings: sensor s at DISTANCES_MM (file order of days)."""
    raw = json.loads((data_dir("data") / MEASURED_FILE).read_text())
    out = {}
    for day in raw["days"]:
        out[int(day["day"])] = np.array([day[f"sensor{s}"] for s in range(8)], dtype=float)
    return out


def measured_source() -> str:
    return json.loads((data_dir("data") / MEASURED_FILE).read_text())["source"]


def response(d_mm: np.ndarray | float, a: float, d0: float, lam: float) -> np.ndarray:
    """The saturating inverse-distance x exponential form of the nominal response."""
    d = np.asarray(d_mm, dtype=float)
    return a / (1.0 + d / d0) * np.exp(-d / lam)


@dataclass(frozen=True)
class Analysis:
    """What `analyse` finds (counts; log-gain standard deviations are natural-log units)."""

    a: float
    d0: float
    lam: float
    fit_rms: float  # counts, fit to the median above-floor curve at 0..60 mm
    fit_max: float
    median_curve: np.ndarray  # median of the 24 raw curves at DISTANCES_MM
    floors: np.ndarray  # (3, 8)
    gains: np.ndarray  # (3, 8)
    floor_median: float  # exp(mean log floor)
    floor_sd: tuple[float, float, float]  # of log f: sensor, day (common), sensor-by-day
    gain_sd: tuple[float, float, float]  # of log g, same three terms
    tail_sd: float  # median within-curve sd at 60..90 mm: bounds the additive noise
    rel_residual_10mm: float  # rms relative residual at 10 mm: bounds the relative noise
    day_scatter: np.ndarray  # median over sensors of the sd across days, per distance


def _two_way(x: np.ndarray) -> tuple[float, float, float]:
    """Sensor, day and residual standard deviations of x (days, sensors), method of moments."""
    n_day, n_s = x.shape
    mu = x.mean()
    a = x.mean(0) - mu
    b = x.mean(1) - mu
    e = x - mu - a[None] - b[:, None]
    se = float(np.sqrt((e ** 2).sum() / ((n_day - 1) * (n_s - 1))))
    sa = float(np.sqrt(max(a.var(ddof=1) - se ** 2 / n_day, 0.0)))
    sb = float(np.sqrt(max(b.var(ddof=1) - se ** 2 / n_s, 0.0)))
    return sa, sb, se


def analyse() -> Analysis:
    """Fit the nominal response and estimate the spreads from the measured curves."""
    from scipy.optimize import least_squares

    days = measured_curves()
    raw = np.stack(list(days.values()))  # (3, 8, 10)
    floors = raw[:, :, 6:].mean(-1)
    above = raw - floors[..., None]
    med = np.median(above.reshape(-1, len(DISTANCES_MM)), axis=0)
    sel = slice(0, 7)  # 0..60 mm
    mm = DISTANCES_MM
    fit = least_squares(lambda p: response(mm[sel], *p) - med[sel], [950.0, 3.0, 20.0],
                        bounds=(0.0, np.inf))
    a, d0, lam = (float(v) for v in fit.x)
    res = response(mm[sel], a, d0, lam) - med[sel]
    r = response(mm, a, d0, lam)
    g_sel = slice(1, 5)  # 10..40 mm
    gains = (above[:, :, g_sel] * r[g_sel]).sum(-1) / (r[g_sel] ** 2).sum()
    model = floors[..., None] + gains[..., None] * r
    rel10 = (raw[:, :, 1] - model[:, :, 1]) / (gains * r[1])
    return Analysis(
        a=a, d0=d0, lam=lam, fit_rms=float(np.sqrt((res ** 2).mean())),
        fit_max=float(np.abs(res).max()),
        median_curve=np.median(raw.reshape(-1, len(mm)), axis=0),
        floors=floors, gains=gains, floor_median=float(np.exp(np.log(floors).mean())),
        floor_sd=_two_way(np.log(floors)), gain_sd=_two_way(np.log(gains)),
        tail_sd=float(np.median(raw[:, :, 6:].std(-1, ddof=1))),
        rel_residual_10mm=float(np.sqrt((rel10 ** 2).mean())),
        day_scatter=np.median(raw.std(0, ddof=1), axis=0))
