"""High-level helpers for scripts and notebooks (model from a config and a checkpoint)."""
from .inference import init_model

__all__ = ['init_model']
