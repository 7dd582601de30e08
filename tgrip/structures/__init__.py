"""Data structures and dataset conventions. ``nuscenes_constants`` is plain Python (the data
tools import it without torch); :class:`BEVDataSample` (mmengine) is imported on first use."""

__all__ = ['BEVDataSample']


def __getattr__(name):
    if name == 'BEVDataSample':
        from .bev_data_sample import BEVDataSample
        return BEVDataSample
    raise AttributeError(f'module {__name__!r} has no attribute {name!r}')
