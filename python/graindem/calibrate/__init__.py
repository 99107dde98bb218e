"""Fit DEM and breakage parameters: designs of experiments, response surfaces, Tavares fits."""
from graindem.calibrate.damage import breakage_by_impact, fit_damage_gamma, fit_t10
from graindem.calibrate.doe import box_behnken
from graindem.calibrate.fracture import IllConditionedWarning, fit_lognormal, fit_size_effect, weighted_e50
from graindem.calibrate.rsm import TargetOutsideDesignError, fit_response_surface

__all__ = ["box_behnken", "fit_response_surface", "TargetOutsideDesignError", "fit_lognormal", "weighted_e50",
           "fit_size_effect", "IllConditionedWarning", "breakage_by_impact", "fit_damage_gamma", "fit_t10"]
