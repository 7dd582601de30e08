"""Learned homoscedastic-uncertainty weighting of the task losses (Kendall et al., 2018).

Hand-written (the authors' weighting): L = (1/K) Σ_k [0.5·exp(−s_k)·L_k + 0.5·s_k], s_k learned
and initialised to 0. The result is split into mmengine loss keys so that their sum is exactly that
formula, while the raw losses and weights are logged under keys without 'loss' (mmengine's
``parse_losses`` sums only keys containing 'loss'; FIERY's ``*_uncertainty`` names would be
logged but never optimised).
"""
from typing import Dict, Mapping, Optional, Sequence, Union

import torch
from mmengine.model import BaseModule
from torch import Tensor, nn

from tgrip.registry import MODELS

__all__ = ['UncertaintyWeighting']


@MODELS.register_module()
class UncertaintyWeighting(BaseModule):
    """Kendall-style weighting of K named losses.

    For each name n with raw loss L_n and log-variance s_n (an ``nn.Parameter``, init 0):

    - ``loss_{n}`` = coeff · exp(−s_n) · L_n / K
    - ``loss_{n}_uncertainty`` = 0.5 · s_n / K
    - ``raw_{n}`` = L_n (detached), ``w_{n}`` = coeff · exp(−s_n) / K (detached, the effective
      multiplier of L_n in the total), ``s_{n}`` = s_n (detached). Log only.

    Summing the ``loss*`` keys gives (1/K) Σ [coeff·e^(−s)·L + 0.5·s]; with s = 0 this is
    coeff · mean(L).

    Args:
        names (Sequence[str], optional): loss names (no 'loss' substring, no '.'), in order.
        num_terms (int, optional): K when ``names`` is not given; the names become
            ``term0``, ``term1``, ... and ``forward`` also accepts a sequence of K losses.
        coeff (float): the 0.5 in front of exp(−s). Default 0.5 (authors' c_k).
    """

    def __init__(self,
                 names: Optional[Sequence[str]] = None,
                 num_terms: Optional[int] = None,
                 coeff: float = 0.5,
                 init_cfg: Optional[dict] = None) -> None:
        super().__init__(init_cfg=init_cfg)
        if names is None:
            if not num_terms or num_terms < 1:
                raise ValueError('UncertaintyWeighting: give names or num_terms >= 1')
            names = [f'term{k}' for k in range(num_terms)]
        names = list(names)
        if num_terms is not None and num_terms != len(names):
            raise ValueError(f'UncertaintyWeighting: num_terms={num_terms} but {len(names)} names')
        if not names or len(set(names)) != len(names):
            raise ValueError(f'UncertaintyWeighting: names must be non-empty and unique: {names}')
        for n in names:
            if 'loss' in n or '.' in n:
                raise ValueError(f"UncertaintyWeighting: name {n!r} must not contain 'loss' "
                                 "(its log keys would be summed) nor '.'")
        self.names = names
        self.coeff = coeff
        self.log_vars = nn.ParameterDict(
            {n: nn.Parameter(torch.zeros(())) for n in names})

    def forward(self, losses: Union[Mapping[str, Tensor], Sequence[Tensor]]) -> Dict[str, Tensor]:
        """Args:
            losses (Mapping[str, Tensor] | Sequence[Tensor]): name -> scalar raw loss (every
                name given at construction must be present), or the K losses in order.

        Returns:
            dict[str, Tensor]: the keys listed in the class docstring.
        """
        if not isinstance(losses, Mapping):
            losses = list(losses)
            if len(losses) != len(self.names):
                raise ValueError(f'UncertaintyWeighting: {len(losses)} losses for '
                                 f'{len(self.names)} terms')
            losses = dict(zip(self.names, losses))
        missing = [n for n in self.names if n not in losses]
        if missing:
            raise KeyError(f'UncertaintyWeighting: missing losses {missing} '
                           f'(got {sorted(losses)})')
        k = len(self.names)
        out = {}
        for n in self.names:
            raw = losses[n]
            s = self.log_vars[n].to(raw.dtype)
            weight = self.coeff * torch.exp(-s) / k
            out[f'loss_{n}'] = weight * raw
            out[f'loss_{n}_uncertainty'] = 0.5 * s / k
            out[f'raw_{n}'] = raw.detach()
            out[f'w_{n}'] = weight.detach()
            out[f's_{n}'] = s.detach()
        return out
