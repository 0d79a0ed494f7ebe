"""Compiled (numba) kernels of the online step's forward passes and Jacobians.

A Case 3 step evaluates two small networks and their Jacobians a few times;
as NumPy calls each costs a microsecond of dispatch for a few dozen flops, so
the hot ones are compiled loops. `cache=True` keeps the machine code under
`__pycache__` so only the first run on a machine pays the compilation.
"""

from __future__ import annotations

import math

from numba import njit


@njit(cache=True)
def narx_forward(W1, b1, w2, b2, S_y, x, hd):
    """`yhat = (w2 . tanh(W1 x + b1) + b2) / S_y`; writes the hidden layer into `hd`."""
    acc = b2
    for j in range(W1.shape[0]):
        a = b1[j]
        for i in range(W1.shape[1]):
            a += W1[j, i] * x[i]
        hd[j] = math.tanh(a)
        acc += w2[j] * hd[j]
    return acc / S_y


@njit(cache=True)
def narx_grads(W1, b1, w2, b2, S_y, x, hd, gx, gth):
    """`yhat`; `gx = d yhat/dx`, `gth = d yhat/d theta` (layout W1, b1, w2, b2)."""
    y = narx_forward(W1, b1, w2, b2, S_y, x, hd)
    h, n = W1.shape
    inv = 1.0 / S_y
    for i in range(n):
        gx[i] = 0.0
    for j in range(h):
        delta = w2[j] * (1.0 - hd[j] * hd[j]) * inv
        for i in range(n):
            gth[j * n + i] = delta * x[i]
            gx[i] += delta * W1[j, i]
        gth[h * n + j] = delta
        gth[h * n + h + j] = hd[j] * inv
    gth[h * n + 2 * h] = inv
    return y


@njit(cache=True)
def narx_value_gain(W1, b1, w2, b2, S_y, x, col, hd):
    """`(yhat, d yhat / d x[col])`."""
    y = narx_forward(W1, b1, w2, b2, S_y, x, hd)
    g = 0.0
    for j in range(W1.shape[0]):
        g += w2[j] * (1.0 - hd[j] * hd[j]) * W1[j, col]
    return y, g / S_y


@njit(cache=True)
def poly_forward(index, theta, S_y, x):
    """`yhat = sum_t theta_t prod_d x[index[t, d]] / S_y` (`index` -1: no factor)."""
    acc = 0.0
    for t in range(index.shape[0]):
        p = theta[t]
        for d in range(index.shape[1]):
            if index[t, d] >= 0:
                p *= x[index[t, d]]
        acc += p
    return acc / S_y


@njit(cache=True)
def poly_grads(index, theta, S_y, x, gx, gth):
    """`yhat`; `gx = d yhat/dx`, `gth = d yhat/d theta`."""
    inv = 1.0 / S_y
    for i in range(gx.size):
        gx[i] = 0.0
    acc = 0.0
    for t in range(index.shape[0]):
        phi = 1.0
        for d in range(index.shape[1]):
            if index[t, d] >= 0:
                phi *= x[index[t, d]]
        gth[t] = phi * inv
        acc += theta[t] * phi
        for d in range(index.shape[1]):  # d phi / d x_i: the product of the other factors
            i = index[t, d]
            if i >= 0:
                rest = 1.0
                for e in range(index.shape[1]):
                    if e != d and index[t, e] >= 0:
                        rest *= x[index[t, e]]
                gx[i] += theta[t] * rest * inv
    return acc * inv


@njit(cache=True)
def poly_value_gain(index, theta, S_y, x, col):
    """`(yhat, d yhat / d x[col])`."""
    acc, g = 0.0, 0.0
    for t in range(index.shape[0]):
        phi = 1.0
        for d in range(index.shape[1]):
            if index[t, d] >= 0:
                phi *= x[index[t, d]]
        acc += theta[t] * phi
        for d in range(index.shape[1]):
            if index[t, d] == col:
                rest = 1.0
                for e in range(index.shape[1]):
                    if e != d and index[t, e] >= 0:
                        rest *= x[index[t, e]]
                g += theta[t] * rest
    return acc / S_y, g / S_y


@njit(cache=True)
def fuzzy_refresh(width_raw, floor, inv_sig, sigmoid):
    """`1 / (floor + softplus(raw))` and `sigmoid(raw)` (the widths' parametrisation)."""
    n, M = width_raw.shape
    for i in range(n):
        for m in range(M):
            r = width_raw[i, m]
            sp = r + math.log1p(math.exp(-r)) if r > 0 else math.log1p(math.exp(r))
            inv_sig[i, m] = 1.0 / (floor + sp)
            sigmoid[i, m] = 1.0 / (1.0 + math.exp(-r))


@njit(cache=True)
def fuzzy_firing(C, centers, inv_sig, d, z, diff, phi):
    """Scaled distances into `diff` (n, M), normalised firing strengths into `phi` (M) (a stable softmax)."""
    n, dim = C.shape
    M = centers.shape[1]
    for i in range(n):
        a = 0.0
        for j in range(dim):
            a += C[i, j] * d[j]
        z[i] = a
    smin = 1e300
    for m in range(M):
        s = 0.0
        for i in range(n):
            v = (z[i] - centers[i, m]) * inv_sig[i, m]
            diff[i, m] = v
            s += v * v
        phi[m] = s
        smin = min(smin, s)
    tot = 0.0
    for m in range(M):
        phi[m] = math.exp(smin - phi[m])
        tot += phi[m]
    for m in range(M):
        phi[m] /= tot


@njit(cache=True)
def fuzzy_value(C, centers, inv_sig, h, S_u, d, z, diff, phi):
    fuzzy_firing(C, centers, inv_sig, d, z, diff, phi)
    u = 0.0
    for m in range(h.shape[0]):
        u += phi[m] * h[m]
    return u / S_u


@njit(cache=True)
def fuzzy_grads(C, centers, inv_sig, sigmoid, h, S_u, d, z, diff, phi, dz, gd, gth):
    """`u`; `gd = du/dd`, `gth = du/dtheta` (layout C, centers, width_raw, consequents)."""
    fuzzy_firing(C, centers, inv_sig, d, z, diff, phi)
    n, dim = C.shape
    M = h.shape[0]
    ubar = 0.0
    for m in range(M):
        ubar += phi[m] * h[m]
    k_c, k_w, k_h = n * dim, n * dim + n * M, n * dim + 2 * n * M
    for i in range(n):
        dz[i] = 0.0
        for m in range(M):
            a = phi[m] * (ubar - h[m]) * (2.0 / S_u) * diff[i, m] * inv_sig[i, m]  # du/dz_i through rule m
            dz[i] += a
            gth[k_c + i * M + m] = -a
            gth[k_w + i * M + m] = -a * diff[i, m] * sigmoid[i, m]
    for j in range(dim):
        gd[j] = 0.0
    for i in range(n):
        for j in range(dim):
            gth[i * dim + j] = dz[i] * d[j]
            gd[j] += dz[i] * C[i, j]
    for m in range(M):
        gth[k_h + m] = phi[m] / S_u
    return ubar / S_u
