"""Collision detection on disturbance estimates (paper sections 2.3 and 3.4).

Takes tau_d arrays from :mod:`mbcd.observers` and thresholds; never imports
identification or sim. Per-sample detectors and filters are in the C++ core.
"""
from .bandpass import (apply_filter, band_pass, band_pass_spec, filter_settling_time, filtered_runs, fit_two_channels,
                       low_pass, low_pass_spec)
from .detector import DetectionResult, Event, causal_acceleration, detect_multi
from .metrics import (collision_intervals, detectable_force, detection_times, evaluate_run, false_alarm_rate,
                      summarize)
from .time_varying import TimeVaryingThresholds
from .thresholds import (Run, StaticThresholds, load_thresholds, model_identity,
                         observer_identity, parameters_hash)
from .tail import (BlockMaximaFit, PotFit, RateEstimate, TailBounds, TailWarning, allocate_rate, decluster,
                   fit_block_maxima, fit_pot, level_for_rate, predicted_rate, tail_bounds)

__all__ = [
    "apply_filter", "band_pass", "band_pass_spec", "filter_settling_time", "filtered_runs", "fit_two_channels",
    "low_pass", "low_pass_spec",
    "DetectionResult", "Event", "causal_acceleration", "detect_multi",
    "collision_intervals", "detectable_force", "detection_times", "evaluate_run", "false_alarm_rate", "summarize",
    "Run", "StaticThresholds", "TimeVaryingThresholds", "load_thresholds", "model_identity",
    "observer_identity", "parameters_hash",
    "BlockMaximaFit", "PotFit", "RateEstimate", "TailBounds", "TailWarning", "allocate_rate", "decluster",
    "fit_block_maxima", "fit_pot", "level_for_rate", "predicted_rate", "tail_bounds",
]
