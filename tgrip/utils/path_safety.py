"""File names built from data (scene names, sample tokens) stay plain names inside their folder.

A scene called ``../../x`` or a token with a ``/`` must not make a tool write outside its output
folder (pictures, GIFs, cache files).
"""
import os.path as osp
import re

__all__ = ['safe_filename', 'path_inside']

_UNSAFE = re.compile(r'[^A-Za-z0-9._-]+')


def safe_filename(name, fallback: str = 'item', max_len: int = 120) -> str:
    """``name`` as one plain file-name part: runs of characters other than letters, digits,
    ``.``, ``_`` and ``-`` become ``_``; no leading dots (no ``..``, no hidden files); at most
    ``max_len`` characters; ``fallback`` when nothing is left."""
    text = _UNSAFE.sub('_', str(name)).lstrip('.')[:max_len]
    return text if text.strip('_') else fallback


def path_inside(folder: str, filename: str) -> str:
    """``folder/filename`` after checking it does not leave ``folder`` (ValueError otherwise)."""
    root = osp.realpath(folder)
    path = osp.realpath(osp.join(root, filename))
    if osp.commonpath([root, path]) != root or path == root:
        raise ValueError(f'file name {filename!r} would leave the output folder {folder}')
    return osp.join(folder, filename)
