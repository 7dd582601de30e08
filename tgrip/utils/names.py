"""The nearest known name to a mistyped one, for error messages that suggest the fix."""
import difflib
from typing import Iterable, Optional

__all__ = ['nearest_name', 'did_you_mean']


def nearest_name(name, candidates: Iterable) -> Optional[str]:
    """The closest of ``candidates`` to ``name`` (difflib ratio >= 0.6), or None."""
    close = difflib.get_close_matches(str(name), [str(c) for c in candidates], n=1)
    return close[0] if close else None


def did_you_mean(name, candidates: Iterable) -> str:
    """``"; did you mean 'x'?"`` for the nearest candidate, or ``''`` when none is close."""
    near = nearest_name(name, candidates)
    return f'; did you mean {near!r}?' if near else ''
