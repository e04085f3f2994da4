"""planrl: DDPO fine-tuning of diffusion motion planners on non-differentiable rewards."""

__version__ = "0.1.0"
