default_scope = 'tgrip'

default_hooks = dict(
    timer=dict(type='IterTimerHook'),
    # LoggerHook that writes the test-results JSON from rank 0 only
    logger=dict(type='RankZeroLoggerHook', interval=50),
    param_scheduler=dict(type='ParamSchedulerHook'),
    checkpoint=dict(type='CheckpointHook', interval=1, max_keep_ckpts=3, save_last=True,
                    save_best='bev/vpq', rule='greater'),
    sampler_seed=dict(type='DistSamplerSeedHook'),
    # RNG states in every checkpoint, restored by --resume
    rng_state=dict(type='RandomStateHook'),
    # pictures: tools/test.py --show-dir DIR turns it on
    visualization=dict(type='BEVVisualizationHook', draw=False),
)

env_cfg = dict(
    cudnn_benchmark=False,
    mp_cfg=dict(mp_start_method='fork', opencv_num_threads=0),
    dist_cfg=dict(backend='nccl'),
)

vis_backends = [dict(type='LocalVisBackend'), dict(type='TensorboardVisBackend')]
visualizer = dict(type='BEVInstanceVisualizer', vis_backends=vis_backends, name='visualizer')

log_processor = dict(type='LogProcessor', window_size=50, by_epoch=True)
log_level = 'INFO'

randomness = dict(seed=0, deterministic=False, diff_rank_seed=True)

load_from = None
resume = False

# SyncBatchNorm under DDP on GPUs (CPU / gloo runs leave it out)
sync_bn = 'torch'
