"""The version of openmm-sc, stated once (pyproject.toml reads it; ``openmm_sc.__version__``)."""

__version__ = "0.1.0"
