"""Lightning callbacks of planrl."""

from planrl.callbacks.dynamic_thresholding import DynamicThresholding

__all__ = ["DynamicThresholding"]
