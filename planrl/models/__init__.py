"""Plain ``nn.Module`` networks: DDPM scheduler, MID denoiser, scene encoder, planner and forecasters."""

from planrl.models.context import PlanningContextEncoder
from planrl.models.denoiser import ConcatSquashLinear, TransformerConcatLinear
from planrl.models.forecaster import DiffusionForecaster, GameTheoreticForecaster, constant_velocity
from planrl.models.planner import DiffusionPlanner, SampleOutput, fit_displacement_stats
from planrl.models.scheduler import DDPMScheduler, StepOutput

__all__ = [
    "ConcatSquashLinear",
    "DDPMScheduler",
    "DiffusionForecaster",
    "DiffusionPlanner",
    "GameTheoreticForecaster",
    "PlanningContextEncoder",
    "SampleOutput",
    "StepOutput",
    "TransformerConcatLinear",
    "constant_velocity",
    "fit_displacement_stats",
]
