"""The segmentation stage: the sticky HDP-HSMM (weak limit) in JAX and NumPyro.

Which function when:

* :func:`fit` fits one task slice of a :class:`~bayeskino.containers.DemoSet`;
  :func:`fit_slices` fits every slice; :func:`fit_arrays` fits any list of (T_n, F) arrays.
  ``config.sampler`` picks the blocked Gibbs sampler (default) or NUTS on the marginal
  likelihood (small data, cross-checks).
* :func:`segmentation_scores` scores a segmentation against labels (accuracy after one-to-one
  matching, purity, NMI, boundary F1); :func:`frame_accuracy` is its first number alone.
* :func:`to_inference_data` turns a posterior into an arviz object (imports arviz lazily).
* :mod:`bayeskino.hsmm.messages` holds the pure-JAX message passing
  (:func:`hsmm_filter`, :func:`hsmm_backward`, :func:`hsmm_sample`, :func:`hsmm_viterbi`).
"""

from __future__ import annotations

from typing import Any

from bayeskino.containers.hsmm import HSMMConfig as HSMMConfig
from bayeskino.containers.hsmm import HSMMPosterior as HSMMPosterior
from bayeskino.containers.hsmm import Segment as Segment
from bayeskino.hsmm.fit import fit as fit
from bayeskino.hsmm.fit import fit_arrays as fit_arrays
from bayeskino.hsmm.fit import fit_slices as fit_slices
from bayeskino.hsmm.messages import hsmm_backward as hsmm_backward
from bayeskino.hsmm.messages import hsmm_filter as hsmm_filter
from bayeskino.hsmm.messages import hsmm_log_likelihood as hsmm_log_likelihood
from bayeskino.hsmm.messages import hsmm_sample as hsmm_sample
from bayeskino.hsmm.messages import hsmm_viterbi as hsmm_viterbi
from bayeskino.hsmm.relabel import frame_accuracy as frame_accuracy
from bayeskino.hsmm.scores import SegmentationScores as SegmentationScores
from bayeskino.hsmm.scores import segmentation_scores as segmentation_scores

__all__ = [
    "HSMMConfig",
    "HSMMPosterior",
    "Segment",
    "SegmentationScores",
    "fit",
    "fit_arrays",
    "fit_slices",
    "frame_accuracy",
    "hsmm_backward",
    "hsmm_filter",
    "hsmm_log_likelihood",
    "hsmm_sample",
    "hsmm_viterbi",
    "segmentation_scores",
    "summary",
    "to_inference_data",
]


def to_inference_data(posterior: HSMMPosterior) -> Any:
    """Arviz ``InferenceData`` (0.23) / ``DataTree`` (1.x) of a posterior; see :mod:`bayeskino.hsmm.arviz`."""
    from bayeskino.hsmm.arviz import to_inference_data as _to

    return _to(posterior)


def summary(posterior: HSMMPosterior) -> Any:
    """Arviz summary table (R-hat, bulk/tail ESS) of the label-invariant and relabelled quantities."""
    from bayeskino.hsmm.arviz import summary as _summary

    return _summary(posterior)
