# The authors' image preprocessing (full-size files, their affine, PIL nearest) for
# configs/official/; the rest as nus_bev.py.
_authors_aug = dict(type='MultiViewImageAug', final_size=(448, 800), resize_scale=(0.495, 0.505),
                    crop_top=(0.0, 0.05), zoom=(0.95, 1.05), rotate=(-2.5, 2.5),
                    interpolation='nearest', style='authors')
official_train_pipeline = [
    dict(type='LoadMultiViewImages'),
    dict(_authors_aug, is_train=True),
    dict(type='BEVRigidAug', max_translation=(30.0, 20.0), max_yaw=20.0),
    dict(type='GenerateBEVTargets', min_visibility=1),
    dict(type='LoadSemanticTargets'),
    dict(type='PackBEVInputs'),
]
official_test_pipeline = [
    dict(type='LoadMultiViewImages'),
    dict(_authors_aug, is_train=False),
    dict(type='GenerateBEVTargets', min_visibility=1),
    dict(type='PackBEVInputs'),
]
