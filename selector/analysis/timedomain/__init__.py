"""Time-domain check: step responses of the exact delayed engine beside the approximated model.

:mod:`.method` integrates the exact DDAE (method of steps, SDIRK2); :mod:`.steps` gives the step
responses of the exact and the approximated models and the time-domain errors; :mod:`.criterion`
the step criterion of the search.
"""

from .method import GAMMA, Trajectory, commensurate_step, discontinuity_orders, grid_links, \
    integrate, plot_range_time
from .criterion import StepVerdict, step_check
from .steps import Accuracy, EndTime, ExactStep, StepResponse, TimeDomain, \
    TimeError, approximate_step_response, comparison_selections, default_end_time, \
    exact_step_response, shortest_end_time, step_responses, time_error, STEPS_PER_END_TIME

__all__ = ["GAMMA", "Trajectory", "commensurate_step", "discontinuity_orders", "grid_links",
           "integrate", "plot_range_time", "Accuracy", "EndTime", "ExactStep", "StepResponse",
           "TimeDomain", "TimeError", "approximate_step_response", "comparison_selections",
           "default_end_time", "exact_step_response", "step_responses", "time_error",
           "StepVerdict", "step_check", "shortest_end_time", "STEPS_PER_END_TIME"]
