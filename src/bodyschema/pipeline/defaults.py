"""The chain's defaults, in one place: the demo's scale, curve and variants, and the stage defaults of a
sweep's trials. This module imports nothing, so that the command line's help can show them at once.
"""

from __future__ import annotations

# ---------------------------------------------------------------------------------------------------
# the demo

#: Demo scale: hours of simulated self-touch (``--hours``; ``--trajectories`` instead for tiny runs). The
#: default is enough for the ``schema`` model to beat every baseline, within the demo's 10 min (README).
DEMO_HOURS = 4.0
#: The thesis's own experience (h): the thesis recipes and ``fast`` train on this much in the demo.
THESIS_HOURS = 1.0
#: Epochs of the demo's thesis variants (Figs. 4.3, 4.5): the first third of the thesis's 301, as
#: ``evaluate`` trains them itself; they show where each variant's curve is headed, at a third of the cost.
VARIANT_EPOCHS = 100
#: Experience-curve points (h) below the run's own experience, and the largest for the thesis recipe: one
#: point below its hour (it gains nothing from more: AP 0.14, 0.13, 0.08 at 0.25, 0.5, 1 h in the reference
#: run), since each costs 301 full-batch epochs (the 0.5 h one took 36 s of a 10 min demo).
CURVE_HOURS = (0.25, 0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 50.0)
THESIS_CURVE_MAX_HOURS = 0.25
#: Every how many skin events the demo's datasets keep one (``prepare --every``).
DEMO_EVERY = 5
#: Joint-target and bias variants that the demo trains for thesis Figs. 4.3 and 4.5.
DEMO_VARIANTS: dict[str, dict[str, str]] = {
    "gaussian": {"joint_target": "gaussian"},
    "bias_both": {"bias": "both"},
    "bias_none": {"bias": "none"},
}


#: The demo's calibration: a recording of a body that differs from the model (offsets ±2°, lengths ±5 mm,
#: angles ±1°), 300 trajectories (about 200 self-touches to fit on, the rest held out); a tiny demo
#: (``--trajectories N``) simulates ``max(N, TINY_CALIBRATION)``.
DEMO_CALIBRATION = {"trajectories": 300, "seed": 2, "body_error": "default", "body_seed": 1}
TINY_CALIBRATION = 12


def demo_curve(hours: float, taxels: bool = False) -> dict[str, list[float]]:
    """Experience-curve points (h) of a demo of ``hours`` h: :data:`CURVE_HOURS` below the run's own
    experience for ``schema`` (and with ``taxels`` for :data:`TAXEL_MODEL`, from
    :data:`TAXEL_CURVE_MIN_HOURS`), and up to :data:`THESIS_CURVE_MAX_HOURS` for the thesis recipe
    (whose full-batch epochs grow with the data)."""
    points = {
        "schema": [h for h in CURVE_HOURS if h < hours],
        "thesis": [h for h in CURVE_HOURS if h < hours and h <= THESIS_CURVE_MAX_HOURS],
    }
    if taxels:
        points[TAXEL_MODEL] = [h for h in CURVE_HOURS if TAXEL_CURVE_MIN_HOURS <= h < hours]
    return points


#: The demo's body schema with a touch output per taxel (``schema`` with ``taxels``), trained beside
#: ``schema`` where the skin is the taxels (the URDF hands'); its curve points start at
#: ``TAXEL_CURVE_MIN_HOURS`` h (each costs about 1.5 times the ``schema`` point of the same experience).
TAXEL_MODEL = "schema_taxels"
TAXEL_CURVE_MIN_HOURS = 1.0


#: Simulator settings that a trial does not name: 200 trajectories (the thesis's scale), seed 0.
SIM_DEFAULTS = {"trajectories": 200, "sim_seed": 0, "hands": "urdf"}
#: Dataset settings that a trial does not name (the thesis's every 5th record; split seed 0).
PREPARE_DEFAULTS = {"every": DEMO_EVERY, "split_seed": 0, "touch_target": "next"}
#: The result columns of each trial: column -> key of the model's row in ``metrics.json``'s
#: ``predictors`` (joint RMSE in deg; touch AUROC, AP and F1 macro-averaged over the 42 regions, F1 at
#: the model's own thresholds; test MSE per output neuron, eq. 4.2).
METRICS = {
    "test_mse": "test_mse",
    "joint_rmse_deg": "joint_rmse_deg_mean",
    "touch_auroc": "touch_auroc_macro",
    "touch_ap": "touch_ap_macro",
    "touch_f1": "touch_f1_macro",
}
#: The result columns of a calibration trial (one whose settings name a ``calibrate_*`` setting): from
#: its ``calibration.json``, the held-out contact distance after the fit (mm RMS), the touch-region error
#: against the simulated truth (mm RMS; NaN without one), the one that the touches' noise is expected to
#: leave (mm RMS, the first-order bound, no truth needed), the workspace error in the forearm frame
#: against the truth and its bound (mm RMS) and the fit's time (s).
CALIBRATION_METRICS = {
    "contact_distance_mm": ("held_out_contact_distance", "after", "rms_mm"),
    "touch_region_mm": ("against_truth", "after", "touch_region", "rms_mm"),
    "touch_region_bound_mm": ("bound", "touch_region_rms_mm"),
    "workspace_forearm_mm": ("against_truth", "after", "workspace", "forearm", "rms_mm"),
    "workspace_forearm_bound_mm": ("bound", "workspace_rms_mm", "forearm"),
    "fit_s": ("fit", "seconds"),
}
#: Calibration settings that a calibration trial does not name.
CALIBRATE_DEFAULTS = {"calibrate_params": "dh", "calibrate_select": "random", "calibrate_prior": False,
                      "calibrate_seed": 0}  # fmt: skip
