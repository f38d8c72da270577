"""Segmentation features of a raw recording: resampled signals and their velocities (numpy only).

:func:`motion_features` is the preparation the docs recommend for a user's own recordings
(``docs/segmenting.md``): resample every recording uniformly to ``rate`` (default 25 Hz, so that
the default ``HSMMConfig.max_duration = 300`` samples holds a 12 s phase) by linear
interpolation, then append the velocities by central differences at that rate. The HSMM
standardises the features itself.
"""

from __future__ import annotations

import numpy as np

from bayeskino.errors import ValidationError

__all__ = ["DEFAULT_RATE", "motion_features"]

#: Sample rate (Hz) that :func:`motion_features` resamples to by default.
DEFAULT_RATE = 25.0


def motion_features(
    signals: np.ndarray, dt: float, *, rate: float = DEFAULT_RATE, labels: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray | None]:
    """Resample one recording to ``rate`` and append its velocities.

    Args:
        signals: (T, F) positions (joint angles, rad; or any smooth signals), sampled every ``dt``.
        dt: sample period of ``signals``, s.
        rate: target sample rate, Hz (the recording is never upsampled beyond its own rate's
            sample count per second: ``rate`` above ``1 / dt`` keeps the original samples).
        labels: optional (T,) int labels, resampled by nearest sample.

    Returns:
        ``(features, labels)``: (T', 2F) ``[signals, velocities]`` at the new rate (velocities in
        units per second) and the resampled (T',) labels (or None).

    Raises:
        ValidationError: wrong shapes, non-finite values, non-positive ``dt`` or ``rate``.
    """
    x = np.asarray(signals, np.float64)
    if x.ndim != 2 or x.shape[0] < 3:
        raise ValidationError(f"motion_features: signals must be (T >= 3, F), got shape {x.shape}.")
    if not np.all(np.isfinite(x)):
        raise ValidationError("motion_features: signals contain NaN or inf; clean or interpolate them first.")
    if not (dt > 0 and rate > 0):
        raise ValidationError(f"motion_features: dt and rate must be > 0, got dt={dt}, rate={rate}.")
    duration = (x.shape[0] - 1) * dt
    new_dt = max(1.0 / rate, dt)
    t_old = np.arange(x.shape[0]) * dt
    t_new = np.arange(int(np.floor(duration / new_dt + 1e-9)) + 1) * new_dt
    resampled = np.stack([np.interp(t_new, t_old, x[:, f]) for f in range(x.shape[1])], axis=1)
    velocity = np.gradient(resampled, new_dt, axis=0)
    out_labels = None
    if labels is not None:
        z = np.asarray(labels)
        if z.shape != (x.shape[0],):
            raise ValidationError(f"motion_features: labels must have shape ({x.shape[0]},), got {z.shape}.")
        out_labels = z[np.clip(np.rint(t_new / dt).astype(np.int64), 0, z.size - 1)]
    return np.hstack([resampled, velocity]), out_labels
