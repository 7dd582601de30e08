"""Text prompts of the text-class cue and of the ``text`` background policy.

One prompt per nuScenes vehicle category, "a photo of a <noun>" (the CLIP zero-shot template; the
authors' map, with "an ambulance" for the article). Both bus categories share
"a photo of a bus"; the emergency classes get their own nouns (the authors' map has them too,
although their dataset code drops emergency vehicles). The background sentence is the authors'.
A config can pass its own ``prompts`` dict to the text / fused teachers; it is part of their
identity.

:data:`NOUN_PROMPTS` are the bare noun phrases ("a car", "a truck", ...) of the sentence-encoder
teacher: a sentence encoder was not trained on CLIP's template, and a shared "a photo of a" makes
its class embeddings more alike (all-MiniLM-L6-v2: cosine car / truck 0.71 with the template,
0.61 without; car / bus 0.62 vs 0.49).
"""
import hashlib
import json
from typing import Dict, List, Mapping, Optional

__all__ = ['CATEGORY_PROMPTS', 'NOUN_PROMPTS', 'BACKGROUND_PROMPT', 'resolve_prompts',
           'prompts_hash', 'class_names_of_prompts']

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

NOUN_PROMPTS: Dict[str, str] = {
    category: prompt.replace('a photo of ', '', 1) for category, prompt in CATEGORY_PROMPTS.items()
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


def class_names_of_prompts(categories: Dict[str, str]) -> Dict[str, str]:
    """prompt -> short class name: the one category's last part ('vehicle.emergency.police' ->
    'police'), or the common dotted prefix of the categories sharing the prompt
    ('vehicle.bus.bendy' + 'vehicle.bus.rigid' -> 'bus')."""
    by_prompt: Dict[str, List[List[str]]] = {}
    for cat, prompt in categories.items():
        parts = cat.split('.')
        by_prompt.setdefault(prompt, []).append(parts[1:] if parts[0] == 'vehicle' and
                                                len(parts) > 1 else parts)
    names = {}
    for prompt, cats in by_prompt.items():
        if len(cats) == 1:
            name = cats[0][-1]
        else:
            common = []
            for level in zip(*cats):
                if len(set(level)) > 1:
                    break
                common.append(level[0])
            name = '.'.join(common) or '+'.join(sorted('.'.join(c) for c in cats))
        names[prompt] = name
    if len(set(names.values())) != len(names):
        names = {p: f'{n}-{i}' for i, (p, n) in enumerate(names.items())}
    return names
