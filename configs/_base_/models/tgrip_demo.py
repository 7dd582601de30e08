# The demo's model: tgrip_tiny.py with one 32-channel head in the BEV encoder (the paper's
# head width), no dropout (docs/data_preparation.md, "The demo"), and the past frames trained
# without a graph: a step costs about three quarters (docs/benchmarks.md, "Cheaper iterations").
_base_ = ['./tgrip_tiny.py']

semantic_head = dict(dropout=0.0)
model = dict(history_no_grad=True, bev_encoder=dict(num_heads=1, dropout=0.0),
             temporal=dict(drop_rate=0.0, attn_drop_rate=0.0, drop_path_rate=0.0))
