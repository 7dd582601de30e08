"""Text prompts of the text-class cue and of the ``text`` background policy.

One prompt per nuScenes vehicle category, "a photo of a <noun>" (the CLIP zero-shot template; the
authors' map, with "an ambulance" for the article). Both bus categories share
"a photo of a bus"; the emergency classes get their own nouns (the authors' map has them too,
although their dataset code drops emergency vehicles). The background sentence is the authors'.
A config can pass its own ``prompts`` dict to the text / fused teachers; it is part of their
identity.
"""
import hashlib
import json
from typing import Dict, Mapping, Optional

__all__ = ['CATEGORY_PROMPTS', 'BACKGROUND_PROMPT', 'resolve_prompts', 'prompts_hash']

CATEGORY_PROMPTS: Dict[str, str] = {
    'vehicle.bicycle': 'a photo of a bicycle',
    'vehicle.bus.bendy': 'a photo of a bus',
    'vehicle.bus.rigid': 'a photo of a bus',
    'vehicle.car': 'a photo of a car',
    'vehicle.construction': 'a photo of a construction vehicle',
    'vehicle.emergency.ambulance': 'a photo of an ambulance',
    'vehicle.emergency.police': 'a photo of a police car',
    'vehicle.motorcycle': 'a photo of a motorcycle',
    'vehicle.trailer': 'a photo of a trailer',
    'vehicle.truck': 'a photo of a truck',
}

BACKGROUND_PROMPT = 'Empty background with no objects'


def resolve_prompts(prompts: Optional[Mapping[str, str]]) -> Dict[str, str]:
    """The category -> prompt map to use (the default above if None), validated."""
    if prompts is None:
        return dict(CATEGORY_PROMPTS)
    if not isinstance(prompts, Mapping) or not prompts:
        raise ValueError(f'prompts must be a non-empty dict category -> prompt, got {prompts!r}')
    bad = {k: v for k, v in prompts.items() if not isinstance(k, str) or not isinstance(v, str)
           or not v.strip()}
    if bad:
        raise ValueError(f'prompts must map category names to non-empty strings: {bad!r}')
    return dict(prompts)


def prompts_hash(prompts: Mapping[str, str]) -> str:
    """Short stable hash of a prompt map (10 hex digits)."""
    text = json.dumps(dict(sorted(prompts.items())), ensure_ascii=True)
    return hashlib.sha256(text.encode()).hexdigest()[:10]
