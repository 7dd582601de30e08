"""Replace submodules of a built model by new module instances (the inference rewrites)."""
from typing import Callable, Dict, List, Optional

from torch import nn

__all__ = ['replace_modules']


def replace_modules(root: nn.Module,
                    build: Callable[[nn.Module], Optional[nn.Module]]) -> List[str]:
    """Put ``build(m)`` in place of every submodule ``m`` of ``root`` for which it returns a
    module (None: keep ``m``), in place. A module held by several parents (shared) is built
    once and the new instance is shared in the same way; ``root`` itself is never replaced.

    Returns:
        list[str]: the qualified names of the replaced modules (a shared one under its first
        name).
    """
    built: Dict[int, Optional[nn.Module]] = {}  # id(old) -> its replacement (None: kept)
    names = []
    # the tree as it is before any replacement (a replacement's children are not visited)
    parents = list(root.named_modules(remove_duplicate=False))
    for parent_name, parent in parents:
        for name, child in list(parent.named_children()):
            if id(child) not in built:
                built[id(child)] = build(child)
                if built[id(child)] is not None:
                    names.append(f'{parent_name}.{name}' if parent_name else name)
            if built[id(child)] is not None:
                setattr(parent, name, built[id(child)])
    return names
