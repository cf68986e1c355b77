"""The general DEM engine: structure-of-arrays state, kernels, generated step loop."""
