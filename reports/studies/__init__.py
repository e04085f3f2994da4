"""Studies that chose or explain settings: the backbone probe, the DDPO diagnosis, sampler quality, the
sampling diagnostic and the closed loop."""
