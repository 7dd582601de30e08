"""Semantic teachers (open_clip image / text / fused, a sentence-encoder text teacher) and the
semantic embedding cache.

Importing this package does not import open_clip (it is loaded when a teacher is described or
built), so the data pipeline can use the cache reader cheaply.
"""
from .base_teacher import BaseSemanticTeacher, describe_teacher, teacher_slug
from .cache_build_lock import CacheBuildLock, CacheLockedError
from .cache_builder import build_semantic_cache
from .crops import (CROP_MODES, EXCLUSION_REASONS, VEHICLE_CATEGORIES, box_corners, plan_sample,
                    project_boxes, square_crop)
from .fused_teacher import FusedTeacher
from .image_crops import ImageCrops, encode_shards, plan_shard, text_table
from .open_clip_image_teacher import OpenCLIPImageTeacher
from .open_clip_teacher import OpenCLIPTeacher
from .open_clip_text_teacher import OpenCLIPTextTeacher
from .prompted_open_clip_teacher import PromptedOpenCLIPTeacher
from .prompts import BACKGROUND_PROMPT, CATEGORY_PROMPTS, NOUN_PROMPTS
from .semantic_cache import (SemanticCache, SemanticCacheError, SemanticCacheNotFoundError,
                             TeacherMismatchError)
from .semantic_cache_writer import SemanticCacheWriter
from .sentence_text_teacher import SentenceTextTeacher
from .tiny_clip import TINY_CLIP_CONFIG, TINY_CLIP_NAME, register_tiny_clip

__all__ = [
    'BaseSemanticTeacher', 'OpenCLIPTeacher', 'OpenCLIPImageTeacher', 'OpenCLIPTextTeacher',
    'PromptedOpenCLIPTeacher', 'FusedTeacher', 'SentenceTextTeacher', 'describe_teacher',
    'teacher_slug', 'SemanticCache',
    'SemanticCacheWriter', 'SemanticCacheError', 'SemanticCacheNotFoundError',
    'TeacherMismatchError', 'plan_sample', 'square_crop', 'box_corners', 'project_boxes',
    'CROP_MODES', 'EXCLUSION_REASONS', 'VEHICLE_CATEGORIES', 'CATEGORY_PROMPTS', 'NOUN_PROMPTS',
    'BACKGROUND_PROMPT', 'TINY_CLIP_NAME', 'TINY_CLIP_CONFIG', 'register_tiny_clip',
    'ImageCrops', 'plan_shard', 'encode_shards', 'text_table', 'CacheBuildLock',
    'CacheLockedError', 'build_semantic_cache'
]
