"""Throughput of the training data pipeline (dataset + transforms + collate) in windows/s."""
import os.path as osp
import statistics
import time

from tgrip.utils.config_loading import load_config

__all__ = ['bench_data']


def bench_data(config: str, workers, windows: int, repeats: int, cfg_options=None) -> list:
    """windows/s of the train pipeline; median over ``repeats`` passes of ``windows`` items."""
    from mmengine.dataset import pseudo_collate
    from mmengine.registry import init_default_scope
    from torch.utils.data import DataLoader

    from tgrip.registry import DATASETS

    cfg = load_config(config, cfg_options)  # + --cfg-options, teacher fields
    init_default_scope(cfg.get('default_scope', 'tgrip'))
    dataset = DATASETS.build(cfg.train_dataloader.dataset)
    n = min(windows, len(dataset))
    subset = [i % len(dataset) for i in range(n)]
    rows = []
    for num_workers in workers:
        rates = []
        for _ in range(repeats):
            loader = DataLoader(
                _Indexed(dataset, subset), batch_size=1, num_workers=num_workers,
                collate_fn=pseudo_collate, shuffle=False)
            start = time.perf_counter()
            count = sum(1 for _ in loader)
            rates.append(count / (time.perf_counter() - start))
        rows.append(dict(section='data', config=osp.basename(config), workers=num_workers,
                         windows=n, windows_per_s=statistics.median(rates),
                         repeats=repeats))
    return rows


class _Indexed:
    """A view of ``dataset`` restricted to ``indices`` (keeps worker start-up in the timing)."""

    def __init__(self, dataset, indices):
        self.dataset, self.indices = dataset, indices

    def __len__(self):
        return len(self.indices)

    def __getitem__(self, i):
        return self.dataset[self.indices[i]]
