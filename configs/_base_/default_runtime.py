# Runtime shared by every config: scope, hooks, logging, seed, environment.
default_scope = 'tgrip'

default_hooks = dict(
    timer=dict(type='IterTimerHook'),
    # mmengine's LoggerHook; the test-results JSON from rank 0 only (mmengine writes it from
    # every rank into one file, which races under tools/dist_test.sh)
    logger=dict(type='RankZeroLoggerHook', interval=50),
    param_scheduler=dict(type='ParamSchedulerHook'),
    # Keep the latest checkpoints for --resume and the best one by the VPQ of the metric.
    checkpoint=dict(type='CheckpointHook', interval=1, max_keep_ckpts=3, save_last=True,
                    save_best='bev/vpq', rule='greater'),
    sampler_seed=dict(type='DistSamplerSeedHook'),
    # RNG states in every checkpoint, restored by --resume (dropout / augmentation continue
    # exactly as in an uninterrupted run)
    rng_state=dict(type='RandomStateHook'),
    # Pictures of the predictions: off; tools/test.py --show-dir DIR sets draw=True and
    # test_out_dir=DIR (PNG per window + GIF per scene under <work_dir>/<timestamp>/DIR).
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

# Fixed seed and distinct per-rank/per-worker seeds (mmengine derives worker seeds from it and
# the epoch through the sampler-seed hook, so augmentation streams differ across epochs).
randomness = dict(seed=0, deterministic=False, diff_rank_seed=True)

load_from = None
resume = False

# Batch norm synchronised across GPUs under DDP (the authors' SyncBatchNorm; with 2 windows per
# GPU plain BN would see tiny batches). mmengine applies it only to distributed runs; CPU (gloo)
# runs leave it out (tgrip.utils.setup_cpu_distributed).
sync_bn = 'torch'
