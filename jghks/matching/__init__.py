"""Stage 5, matching (pure JAX): weighted descriptor distances, time-scale weights fitted with
optimistix (:mod:`~jghks.matching.fit`), and the evaluation protocol
(:mod:`~jghks.matching.evaluate`). Inputs are descriptors from :mod:`jghks.kernels.descriptors`.
"""

from .evaluate import (
    EPSILONS as EPSILONS,
    cmc as cmc,
    curve_area as curve_area,
    error_curve as error_curve,
    nearest_neighbours as nearest_neighbours,
    true_match_ranks as true_match_ranks,
)
from .fit import (
    CHUNK_ELEMENTS as CHUNK_ELEMENTS,
    TrainingSet as TrainingSet,
    converged as converged,
    fit_time_weights as fit_time_weights,
    minimise_time_weights as minimise_time_weights,
    fitted_weights as fitted_weights,
    matching_loss as matching_loss,
    params_from_weights as params_from_weights,
    sample_candidates as sample_candidates,
    training_set as training_set,
    uniform_weights as uniform_weights,
    weighted_sq_distance as weighted_sq_distance,
    weights_from_params as weights_from_params,
)
