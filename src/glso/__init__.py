"""glso: sample-efficient robot design automation (GLSO: grammar, MuJoCo + MPPI, latent-space BO)."""

__version__ = "0.1.0"
