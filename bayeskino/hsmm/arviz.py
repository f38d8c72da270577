"""The arviz adapter: the only module of bayeskino that imports arviz.

arviz 0.23 (what Python 3.11 resolves) returns ``InferenceData`` from ``from_dict(posterior=...)``;
arviz >= 1.0 (Python >= 3.12) takes ``from_dict({"posterior": {...}})`` and returns a
``DataTree``. Passing the 1.x form to 0.23 silently builds an object-dtype variable, so the
version is checked here, once.

Variables (all ``(chain, draw, ...)``): label-invariant ``log_likelihood`` (summed over
sequences), ``num_segments`` (summed), ``num_used_states`` (states occupied in the draw) and,
relabelled to the reference, ``duration_mean (state)``, ``transition (state, next)`` and
``occupancy (state)`` of the used states. In a draw where a state labels no frame its duration
and transition row are prior draws: they are NaN there (so R-hat and ESS of that state read
NaN instead of mixing prior draws into a posterior summary).
"""

from __future__ import annotations

import warnings
from typing import Any

import arviz as az
import numpy as np

from bayeskino.containers.hsmm import HSMMPosterior

__all__ = ["ARVIZ_MAJOR", "posterior_variables", "summary", "to_inference_data"]

ARVIZ_MAJOR = int(az.__version__.split(".")[0])


def posterior_variables(posterior: HSMMPosterior) -> tuple[dict[str, np.ndarray], dict[str, list[str]], dict]:
    """The diagnostic variables as numpy arrays, with their dims and coords."""
    used = posterior.used_states
    counts = posterior.state_frames()
    occupancy = counts / sum(s.shape[-1] for s in posterior.state_draws)
    # A state empty in a draw has prior-drawn parameters there: NaN, not posterior draws.
    empty = (counts == 0)[:, :, used]
    transition = posterior.transition[:, :, used][:, :, :, used]
    variables = {
        "log_likelihood": posterior.log_likelihood.sum(-1),
        "num_used_states": (counts > 0).sum(-1).astype(float),
        "duration_mean": np.where(empty, np.nan, posterior.duration_mean()[:, :, used]),
        "transition": np.where(empty[..., None], np.nan, transition),
        "occupancy": occupancy[:, :, used],
    }
    if posterior.num_segments is not None:
        variables["num_segments"] = posterior.num_segments.sum(-1).astype(float)
    dims = {"duration_mean": ["state"], "transition": ["state", "next"], "occupancy": ["state"]}
    coords = {"state": used.tolist(), "next": used.tolist()}
    return variables, dims, coords


def to_inference_data(posterior: HSMMPosterior) -> Any:
    """Arviz object (``InferenceData`` on arviz 0.x, ``DataTree`` on 1.x) of the diagnostics variables.

    Args:
        posterior: a fitted, relabelled posterior.

    Returns:
        The arviz container with a ``posterior`` group.
    """
    variables, dims, coords = posterior_variables(posterior)
    if ARVIZ_MAJOR >= 1:  # pragma: no cover - not installable on Python 3.11
        return az.from_dict({"posterior": variables}, dims=dims, coords=coords)
    return az.from_dict(posterior=variables, dims=dims, coords=coords)


def summary(posterior: HSMMPosterior, var_names: list[str] | None = None) -> Any:
    """Arviz summary (pandas DataFrame): mean, sd, MCSE, bulk/tail ESS and R-hat per variable."""
    idata = to_inference_data(posterior)
    names = var_names or ["log_likelihood", "num_segments", "num_used_states", "duration_mean"]
    names = [n for n in names if n in _group(idata).data_vars]
    with warnings.catch_warnings():
        # constant draws (e.g. the number of used states) have no variance: R-hat is NaN, not an error
        warnings.filterwarnings("ignore", message="(invalid value|divide by zero) encountered", category=RuntimeWarning)
        return az.summary(idata, var_names=names)


def _group(idata: Any) -> Any:
    return idata["posterior"] if ARVIZ_MAJOR >= 1 else idata.posterior  # pragma: no branch
