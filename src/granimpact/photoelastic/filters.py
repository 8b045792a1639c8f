"""Zero-phase low-pass filtering of sampled signals, derivatives, and their uncertainty."""

from __future__ import annotations

import numpy as np

from ..errors import InputError

DEFAULT_CUTOFF_HZ = 133.0  #: the cutoff used for 10 kHz impact films (acceleration and force)


def lowpass(x, dt: float, cutoff: float, order: int = 4) -> np.ndarray:
    """Forward-backward Butterworth filter (no phase lag) of samples ``x`` spaced ``dt``;
    ``cutoff`` in 1/(units of dt), below the Nyquist frequency 1/(2 dt)."""
    from scipy import signal

    x = np.asarray(x, float)
    if not 0 < cutoff < 0.5 / dt:
        raise InputError(f"cutoff: must be in (0, {0.5 / dt:g}) (below the Nyquist frequency of "
                         f"the frame rate), got {cutoff:g}")
    if x.shape[0] < 4:
        raise InputError(f"signal: need at least 4 samples, got {x.shape[0]}")
    sos = signal.butter(order, cutoff, fs=1.0 / dt, output="sos")
    return signal.sosfiltfilt(sos, x, axis=0, padlen=min(3 * int(round(1 / (cutoff * dt))),
                                                        x.shape[0] - 1))


def derivatives(z, dt: float, cutoff: float, order: int = 4):
    """Filtered (z, dz/dt, d2z/dt2): low-pass, then central differences."""
    zs = lowpass(z, dt, cutoff, order)
    v = np.gradient(zs, dt)
    return zs, v, np.gradient(v, dt)


def propagated_errors(sigma, dt: float, cutoff: float, order: int = 4, n_draws: int = 200,
                      seed: int = 0):
    """Standard errors of the filtered (z, v, a) for independent sample errors ``sigma``.

    The filter and differences are linear, so the errors follow exactly from the operator
    matrix for records up to 2000 samples (applied to the identity), else from ``n_draws``
    seeded noise draws.
    """
    sigma = np.asarray(sigma, float)
    n = sigma.size
    if n <= 2000:
        E = np.diag(sigma)
        zs = lowpass(E, dt, cutoff, order)
        v = np.gradient(zs, dt, axis=0)
        a = np.gradient(v, dt, axis=0)
        return tuple(np.sqrt((M ** 2).sum(axis=1)) for M in (zs, v, a))
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(n, n_draws)) * sigma[:, None]
    zs = lowpass(X, dt, cutoff, order)
    v = np.gradient(zs, dt, axis=0)
    a = np.gradient(v, dt, axis=0)
    return tuple(M.std(axis=1) for M in (zs, v, a))
