"""One way for every tool to read a config: file, then ``--cfg-options``, then the late-bound
teacher fields (:func:`resolve_semantic_refs`), in that order."""
from typing import Optional

from mmengine.config import Config

from .semantic_refs import resolve_semantic_refs

__all__ = ['load_config']


def load_config(path: str, cfg_options: Optional[dict] = None) -> Config:
    """``Config.fromfile(path)``, ``cfg_options`` merged in (when given), teacher fields filled."""
    cfg = Config.fromfile(path)
    if cfg_options:
        cfg.merge_from_dict(cfg_options)
    return resolve_semantic_refs(cfg)
