"""What :class:`StreamingPredictor` returns for one frame."""
from dataclasses import dataclass, field
from typing import Dict, List, Optional

from torch import Tensor

from tgrip.structures import BEVDataSample

__all__ = ['StreamResult']


@dataclass
class StreamResult:
    """One streamed frame's prediction.

    Attributes:
        data_sample (BEVDataSample): the predictions, as :meth:`TGRIP.predict` writes them
            (``pred_segmentation`` / ``pred_instance`` (T_out, H, W), ``pred_flow``, ...), and the
            present frame's ``token`` / ``scene_token`` / ``scene_name`` as meta.
        outputs (dict[str, Tensor]): the network outputs (B = 1), e.g. ``segmentation``
            (1, T_out, 2, H, W) logits.
        window_tokens (list[str]): sample tokens of the T_in input frames, oldest first (a
            repeated token = a warm-up frame filled by repetition).
        num_real_frames (int): distinct frames in the window (< T_in during warm-up).
        reset (bool): the state was reset at this frame (first frame, new scene or a gap).
        timings_ms (dict[str, float]): wall time of the stages of this step.
        reset_reason (str, optional): why the state was reset (``'start'``, ``'scene change'``,
            a timestamp gap).
        images (Tensor, optional): (N, 3, H, W) uint8 network images of the present frame.
    """
    data_sample: BEVDataSample
    outputs: Dict[str, Tensor]
    window_tokens: List[str]
    num_real_frames: int
    reset: bool
    timings_ms: Dict[str, float] = field(default_factory=dict)
    reset_reason: Optional[str] = None
    images: Optional[Tensor] = None
