"""pipelines: simulation-matching loops, comparison, diagnosis and reports of kgcal."""
__version__ = "0.1.0"
