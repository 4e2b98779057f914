"""Time-domain check: step responses of the exact delayed engine beside the approximated model.

:mod:`.method_of_steps` integrates the exact DDAE (SDIRK2); :mod:`.step_response` gives the step
responses of the exact and the approximated models and the time-domain errors; :mod:`.criterion`
the step criterion of the search.
"""

from .method_of_steps import GAMMA, Trajectory, commensurate_step, discontinuity_orders, grid_links, \
    integrate, plot_range_time
from .criterion import StepVerdict, step_check
from .step_response import Accuracy, EndTime, ExactStep, StepResponse, TimeDomain, \
    TimeError, approximate_step_response, check_end_time, comparison_selections, \
    default_end_time, end_time_bounds, exact_step_response, longest_end_time, \
    shortest_end_time, simulate_steps, time_error, STEPS_PER_END_TIME

__all__ = ["GAMMA", "Trajectory", "commensurate_step", "discontinuity_orders", "grid_links",
           "integrate", "plot_range_time", "Accuracy", "EndTime", "ExactStep", "StepResponse",
           "TimeDomain", "TimeError", "approximate_step_response", "check_end_time",
           "comparison_selections", "default_end_time", "end_time_bounds",
           "exact_step_response", "simulate_steps", "time_error", "StepVerdict", "step_check",
           "shortest_end_time", "longest_end_time", "STEPS_PER_END_TIME"]
