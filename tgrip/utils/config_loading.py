"""One way for every tool to read a config: file, then ``--cfg-options``, then the late-bound
teacher fields (:func:`resolve_semantic_refs`), in that order."""
import importlib.util
import os.path as osp
import sys
from typing import Optional

from mmengine.config import Config
from mmengine.utils import import_modules_from_strings

from .semantic_refs import resolve_semantic_refs

__all__ = ['load_config']


def _import_custom_modules(cfg: Config, path: str) -> None:
    """Import ``custom_imports``. A plugin package that is not installed (``projects.X`` of the
    mmdet3d convention) is looked up in the folders above the config file, so the tools need
    neither a ``sys.path`` edit nor a particular working directory."""
    custom = cfg.get('custom_imports')
    if not custom:
        return
    for name in custom.get('imports', []):
        top = name.split('.')[0]
        if importlib.util.find_spec(top) is not None:
            continue
        folder = osp.dirname(osp.abspath(path))
        while osp.dirname(folder) != folder:
            if osp.isdir(osp.join(folder, top)) or osp.isfile(osp.join(folder, f'{top}.py')):
                sys.path.insert(0, folder)
                break
            folder = osp.dirname(folder)
    import_modules_from_strings(**custom)


def load_config(path: str, cfg_options: Optional[dict] = None) -> Config:
    """``Config.fromfile(path)``, ``cfg_options`` merged in (when given), teacher fields filled."""
    cfg = Config.fromfile(path, import_custom_modules=False)
    _import_custom_modules(cfg, path)
    if cfg_options:
        cfg.merge_from_dict(cfg_options)
    return resolve_semantic_refs(cfg)
