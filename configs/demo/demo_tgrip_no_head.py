# Demo, stage-2 control: demo_tgrip.py without the semantic head and its targets. The same start
# (stage 1), data, frozen modules, iterations and learning rates, so stage 2 against it measures
# the head alone (tools/analysis_tools/demo_seeds.py; docs/benchmarks.md "Demo over seeds").
_base_ = ['./demo_tgrip.py']

model = dict(semantic_head=None, test_cfg=dict(semantic=False))
train_pipeline = [t for t in _base_.train_pipeline if t['type'] != 'LoadSemanticTargets']
test_pipeline = [t for t in _base_.test_pipeline if t['type'] != 'LoadSemanticTargets']
train_dataloader = dict(dataset=dict(pipeline=train_pipeline))
test_dataloader = dict(dataset=dict(pipeline=test_pipeline))
test_evaluator = [dict(type='BEVInstanceMetric')]
