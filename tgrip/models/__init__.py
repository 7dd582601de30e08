"""Model components; importing this package registers them (the MODELS registry's location)."""
from .backbones import *  # noqa: F401,F403
from .bev_encoders import *  # noqa: F401,F403
from .bev_necks import *  # noqa: F401,F403
from .heads import *  # noqa: F401,F403
from .layers import *  # noqa: F401,F403
from .losses import *  # noqa: F401,F403
from .necks import *  # noqa: F401,F403
from .predictors import *  # noqa: F401,F403
from .temporal import *  # noqa: F401,F403
from . import backbones, bev_encoders, bev_necks, heads, layers, losses, necks, predictors, temporal
from .data_preprocessor import BEVDataPreprocessor
from .tgrip import TGRIP

__all__ = (backbones.__all__ + bev_encoders.__all__ + bev_necks.__all__ + heads.__all__ + layers.__all__
           + losses.__all__ + necks.__all__ + predictors.__all__ + temporal.__all__
           + ['BEVDataPreprocessor', 'TGRIP'])
