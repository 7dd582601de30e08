"""Every registry of the project (and nothing else defines one).

Each is a child of mmengine's root registry of the same name with scope ``'tgrip'``, so a config
with ``default_scope='tgrip'`` finds tgrip's components first and falls back to mmengine's (and
mmcv's, which registers into the roots) for names like ``AdamW`` or ``OneCycleLR``. ``locations``
lists the packages imported on the first build or lookup, so no module has to be imported by hand.
``TEACHERS`` is new: semantic teachers (CLIP / SigLIP2 towers) used offline to build the semantic
ground truth.
"""
from mmengine.registry import DATA_SAMPLERS as MMENGINE_DATA_SAMPLERS
from mmengine.registry import DATASETS as MMENGINE_DATASETS
from mmengine.registry import EVALUATOR as MMENGINE_EVALUATOR
from mmengine.registry import FUNCTIONS as MMENGINE_FUNCTIONS
from mmengine.registry import HOOKS as MMENGINE_HOOKS
from mmengine.registry import INFERENCERS as MMENGINE_INFERENCERS
from mmengine.registry import LOG_PROCESSORS as MMENGINE_LOG_PROCESSORS
from mmengine.registry import LOOPS as MMENGINE_LOOPS
from mmengine.registry import METRICS as MMENGINE_METRICS
from mmengine.registry import MODEL_WRAPPERS as MMENGINE_MODEL_WRAPPERS
from mmengine.registry import MODELS as MMENGINE_MODELS
from mmengine.registry import \
    OPTIM_WRAPPER_CONSTRUCTORS as MMENGINE_OPTIM_WRAPPER_CONSTRUCTORS
from mmengine.registry import OPTIM_WRAPPERS as MMENGINE_OPTIM_WRAPPERS
from mmengine.registry import OPTIMIZERS as MMENGINE_OPTIMIZERS
from mmengine.registry import PARAM_SCHEDULERS as MMENGINE_PARAM_SCHEDULERS
from mmengine.registry import \
    RUNNER_CONSTRUCTORS as MMENGINE_RUNNER_CONSTRUCTORS
from mmengine.registry import RUNNERS as MMENGINE_RUNNERS
from mmengine.registry import TASK_UTILS as MMENGINE_TASK_UTILS
from mmengine.registry import TRANSFORMS as MMENGINE_TRANSFORMS
from mmengine.registry import VISBACKENDS as MMENGINE_VISBACKENDS
from mmengine.registry import VISUALIZERS as MMENGINE_VISUALIZERS
from mmengine.registry import \
    WEIGHT_INITIALIZERS as MMENGINE_WEIGHT_INITIALIZERS
from mmengine.registry import Registry

__all__ = [
    'RUNNERS', 'RUNNER_CONSTRUCTORS', 'HOOKS', 'DATASETS', 'DATA_SAMPLERS', 'TRANSFORMS', 'MODELS',
    'WEIGHT_INITIALIZERS', 'OPTIMIZERS', 'OPTIM_WRAPPERS', 'OPTIM_WRAPPER_CONSTRUCTORS',
    'PARAM_SCHEDULERS', 'METRICS', 'EVALUATOR', 'TASK_UTILS', 'VISUALIZERS', 'VISBACKENDS',
    'LOG_PROCESSORS', 'INFERENCERS', 'FUNCTIONS', 'LOOPS', 'MODEL_WRAPPERS', 'TEACHERS',
    'RUNTIME_BACKENDS'
]

RUNNERS = Registry('runner', parent=MMENGINE_RUNNERS, scope='tgrip', locations=['tgrip.engine'])
RUNNER_CONSTRUCTORS = Registry(
    'runner constructor', parent=MMENGINE_RUNNER_CONSTRUCTORS, scope='tgrip',
    locations=['tgrip.engine'])
LOOPS = Registry('loop', parent=MMENGINE_LOOPS, scope='tgrip', locations=['tgrip.engine'])
HOOKS = Registry('hook', parent=MMENGINE_HOOKS, scope='tgrip', locations=['tgrip.engine'])

DATASETS = Registry('dataset', parent=MMENGINE_DATASETS, scope='tgrip',
                    locations=['tgrip.datasets.nuscenes_bev_dataset'])
DATA_SAMPLERS = Registry('data sampler', parent=MMENGINE_DATA_SAMPLERS, scope='tgrip',
                         locations=['tgrip.datasets.nuscenes_bev_dataset'])
TRANSFORMS = Registry('transform', parent=MMENGINE_TRANSFORMS, scope='tgrip',
                      locations=['tgrip.datasets.transforms'])

MODELS = Registry('model', parent=MMENGINE_MODELS, scope='tgrip', locations=['tgrip.models'])
MODEL_WRAPPERS = Registry('model_wrapper', parent=MMENGINE_MODEL_WRAPPERS, scope='tgrip',
                          locations=['tgrip.models'])
WEIGHT_INITIALIZERS = Registry('weight initializer', parent=MMENGINE_WEIGHT_INITIALIZERS,
                               scope='tgrip', locations=['tgrip.models'])
TASK_UTILS = Registry('task util', parent=MMENGINE_TASK_UTILS, scope='tgrip',
                      locations=['tgrip.models'])

OPTIMIZERS = Registry('optimizer', parent=MMENGINE_OPTIMIZERS, scope='tgrip',
                      locations=['tgrip.engine'])
OPTIM_WRAPPERS = Registry('optim_wrapper', parent=MMENGINE_OPTIM_WRAPPERS, scope='tgrip',
                          locations=['tgrip.engine'])
OPTIM_WRAPPER_CONSTRUCTORS = Registry(
    'optimizer wrapper constructor', parent=MMENGINE_OPTIM_WRAPPER_CONSTRUCTORS, scope='tgrip',
    locations=['tgrip.engine'])
PARAM_SCHEDULERS = Registry('parameter scheduler', parent=MMENGINE_PARAM_SCHEDULERS,
                            scope='tgrip', locations=['tgrip.engine'])

METRICS = Registry('metric', parent=MMENGINE_METRICS, scope='tgrip',
                   locations=['tgrip.evaluation'])
EVALUATOR = Registry('evaluator', parent=MMENGINE_EVALUATOR, scope='tgrip',
                     locations=['tgrip.evaluation'])

VISUALIZERS = Registry('visualizer', parent=MMENGINE_VISUALIZERS, scope='tgrip',
                       locations=['tgrip.visualization'])
VISBACKENDS = Registry('vis_backend', parent=MMENGINE_VISBACKENDS, scope='tgrip',
                       locations=['tgrip.visualization'])
LOG_PROCESSORS = Registry('log_processor', parent=MMENGINE_LOG_PROCESSORS, scope='tgrip',
                          locations=['tgrip.engine'])
INFERENCERS = Registry('inferencer', parent=MMENGINE_INFERENCERS, scope='tgrip',
                       locations=['tgrip.engine'])
FUNCTIONS = Registry('function', parent=MMENGINE_FUNCTIONS, scope='tgrip',
                     locations=['tgrip.engine'])

# Semantic teachers: frozen vision-language towers that embed vehicle crops offline.
TEACHERS = Registry('teacher', scope='tgrip', locations=['tgrip.teachers'])

# Runtime backends: run exported ONNX graphs (tools/deployment/export_onnx.py) with the outputs
# of the torch model's inference forward (ONNX Runtime, OpenVINO).
RUNTIME_BACKENDS = Registry('runtime backend', scope='tgrip', locations=['tgrip.apis.backends'])
