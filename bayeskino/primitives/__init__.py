"""Motion primitives (torch + Pyro): extraction, DTW alignment, the CNMP, variants and the library.

Which function when:

- :func:`build_library` — the whole stage for one task slice: demos + HSMM posterior in,
  :class:`~bayeskino.containers.PrimitiveLibrary` out.
- :func:`predict` / :func:`load_network` — use a (saved) library without retraining;
  :func:`with_variant_std` fills in the variants' σ of a library saved before it was stored.
- :func:`extract`, :func:`align`, :func:`train`, :func:`calibrate`, :func:`cross_validate` —
  the steps, for experiments and held-out checks.
- :func:`posterior_from_labels` — a posterior from ground-truth phase labels (tests, benchmarks).
"""

from bayeskino.primitives.ground_truth import posterior_from_labels as posterior_from_labels
from bayeskino.primitives.instances import align as align
from bayeskino.primitives.instances import by_state as by_state
from bayeskino.primitives.instances import extract as extract
from bayeskino.primitives.library import build_library as build_library
from bayeskino.primitives.library import build_library_from_instances as build_library_from_instances
from bayeskino.primitives.library import load_network as load_network
from bayeskino.primitives.library import predict as predict
from bayeskino.primitives.library import variant_stds as variant_stds
from bayeskino.primitives.library import with_variant_std as with_variant_std
from bayeskino.primitives.train import TrainedCNMP as TrainedCNMP
from bayeskino.primitives.train import calibrate as calibrate
from bayeskino.primitives.train import train as train
from bayeskino.primitives.validation import CrossValidation as CrossValidation
from bayeskino.primitives.validation import cross_validate as cross_validate
from bayeskino.primitives.variants import AbstractScore as AbstractScore
from bayeskino.primitives.variants import InverseScore as InverseScore
from bayeskino.primitives.variants import SoftmaxScore as SoftmaxScore
from bayeskino.primitives.variants import score_rule as score_rule

__all__ = [
    "AbstractScore",
    "CrossValidation",
    "InverseScore",
    "SoftmaxScore",
    "TrainedCNMP",
    "align",
    "build_library",
    "build_library_from_instances",
    "by_state",
    "calibrate",
    "cross_validate",
    "extract",
    "load_network",
    "posterior_from_labels",
    "predict",
    "score_rule",
    "train",
    "variant_stds",
    "with_variant_std",
]
