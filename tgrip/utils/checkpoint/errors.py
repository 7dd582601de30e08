"""The errors of checkpoint loading and saving (one base class, one subclass per failure)."""
import pickle

__all__ = ['CheckpointError', 'UnsafeCheckpointError', 'CheckpointReadError',
           'CheckpointMismatchError', 'NonFiniteCheckpointError']


class CheckpointError(RuntimeError):
    """A checkpoint that cannot be used."""


class UnsafeCheckpointError(CheckpointError, pickle.UnpicklingError):
    """The file needs a global outside the allowlist (loading it could run code)."""


class CheckpointReadError(CheckpointError):
    """The file is truncated, empty or not a torch checkpoint."""


class CheckpointMismatchError(CheckpointError, ValueError):
    """The checkpoint does not fit the model / config it is loaded into."""


class NonFiniteCheckpointError(CheckpointError, FloatingPointError):
    """A checkpoint about to be written (or resumed) holds NaN / inf tensors."""
