# The paper's schedule shape at the demo's scale; each demo stage sets its epochs and lr.
_base_ = ['./onecycle_70e.py', '../default_runtime.py']

default_hooks = dict(logger=dict(interval=20), checkpoint=dict(max_keep_ckpts=1))
log_processor = dict(window_size=20)
vis_backends = [dict(type='LocalVisBackend')]
visualizer = dict(vis_backends=vis_backends)
