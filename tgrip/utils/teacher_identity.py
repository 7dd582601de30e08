"""The identity of the semantic teacher a config names, from the config alone.

It sits below the teachers because the late binding of configs (:mod:`.semantic_refs`) needs the
teacher's embedding width before anything is built; it asks the ``TEACHERS`` registry, whose
first lookup imports the registered teachers (its ``locations``), so this module imports none.
"""
from tgrip.registry import TEACHERS

__all__ = ['describe_teacher']


def describe_teacher(cfg: dict) -> dict:
    """Identity of the teacher a config dict names, without building it.

    Args:
        cfg (dict): a ``semantic_teacher`` config (``type`` + the class's arguments).

    Returns:
        dict: ``identity`` (str: model, weights, preprocessing, prompts), ``embed_dim`` (int) and
        ``slug`` (the store's folder name under ``semantic_cache.root``).
    """
    if not isinstance(cfg, dict) or 'type' not in cfg:
        raise ValueError(f'a semantic_teacher config must be a dict with a "type", got {cfg!r}')
    kwargs = dict(cfg)
    kind = kwargs.pop('type')
    cls = kind if isinstance(kind, type) else TEACHERS.get(kind)
    if cls is None:
        raise KeyError(f'semantic teacher type {kind!r} is not registered in TEACHERS '
                       f'(known: {sorted(TEACHERS.module_dict)})')
    return cls.describe(**kwargs)
