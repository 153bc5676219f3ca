#!/usr/bin/env python3
"""Reference values for savgol_test.cpp: scipy.signal.savgol_filter(mode='interp') re-derived
with numpy only (scipy is not installed here), following scipy's own algorithm:
  - interior: savgol_coeffs (least squares via lstsq on the Vandermonde system, positions
    -pos .. w-1-pos with pos = w//2 or w//2 - 0.5 for even w), applied with convolve1d's centring;
  - edges: np.polyfit over the first/last w samples, np.polyder, np.polyval at the samples.
Run: /usr/bin/python3 tests/unit/metrics/savgol_reference.py
"""
import math

import numpy as np


def savgol_coeffs(w, p, deriv, delta):
    half, rem = divmod(w, 2)
    pos = half if rem else half - 0.5
    x = np.arange(-pos, w - pos, dtype=float)[::-1]  # use='conv'
    order = np.arange(p + 1).reshape(-1, 1)
    a = x ** order
    y = np.zeros(p + 1)
    y[deriv] = math.factorial(deriv) / delta ** deriv
    coeffs, *_ = np.linalg.lstsq(a, y, rcond=None)
    return coeffs


def convolve1d_constant(x, weights):
    # scipy.ndimage.convolve1d(mode='constant', cval=0): reversed weights, origin -1 for even.
    w = weights[::-1]
    origin = 0 if len(w) % 2 else -1
    centre = len(w) // 2 + origin
    out = np.zeros(len(x))
    for i in range(len(x)):
        acc = 0.0
        for j in range(len(w)):
            k = i + j - centre
            if 0 <= k < len(x):
                acc += w[j] * x[k]
        out[i] = acc
    return out


def fit_edge(x, start, stop, istart, istop, p, deriv, delta, y):
    xx = np.arange(stop - start)
    poly = np.polyfit(xx, x[start:stop], p)
    if deriv > 0:
        poly = np.polyder(poly, deriv)
    vals = np.polyval(poly, np.arange(istart - start, istop - start))
    y[istart:istop] = vals / delta ** deriv


def savgol_filter(x, w, p, deriv=0, delta=1.0):
    x = np.asarray(x, dtype=float)
    y = convolve1d_constant(x, savgol_coeffs(w, p, deriv, delta))
    half = w // 2
    fit_edge(x, 0, w, 0, half, p, deriv, delta, y)
    n = len(x)
    fit_edge(x, n - w, n, n - half, n, p, deriv, delta, y)
    return y


def show(name, v):
    print(f"// {name}")
    print("{" + ", ".join(f"{a:.17g}" for a in v) + "}")


if __name__ == "__main__":
    i = np.arange(20, dtype=float)
    x = np.sin(0.3 * i) + 0.05 * i ** 2 + np.where(i % 3 == 0, 0.2, -0.1)
    show("x", x)
    show("w8 p2 d0", savgol_filter(x, 8, 2))
    show("w15 p2 d1 delta0.1", savgol_filter(x, 15, 2, 1, 0.1))
    show("w5 p2 d1 delta0.1", savgol_filter(x, 5, 2, 1, 0.1))
    show("w5 p3 d2 delta0.1", savgol_filter(x, 5, 3, 2, 0.1))
    show("w7 p2 d0", savgol_filter(x, 7, 2))
    show("first6 w6 p2 d0", savgol_filter(x[:6], 6, 2))
    show("first5 w5 p3 d1 delta0.1", savgol_filter(x[:5], 5, 3, 1, 0.1))
