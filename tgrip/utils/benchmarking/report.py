"""Where a benchmark ran and its rows as a Markdown table (``tools/benchmark.py``)."""
import os
import platform

__all__ = ['machine', 'format_table']


def machine() -> dict:
    import torch
    cpu = platform.processor() or platform.machine()
    try:
        with open('/proc/cpuinfo') as f:
            cpu = next(ln.split(':', 1)[1].strip() for ln in f if ln.startswith('model name'))
    except (OSError, StopIteration):
        pass
    info = dict(cpu=cpu, cores=os.cpu_count(), python=platform.python_version(),
                torch=torch.__version__, torch_threads=torch.get_num_threads())
    if torch.cuda.is_available():
        info['gpu'] = torch.cuda.get_device_name(0)
    return info


def format_table(rows) -> str:
    lines = ['| section | config | setting | result |', '|---|---|---|---|']
    for r in rows:
        if r['section'] == 'data':
            lines.append(f'| data | {r["config"]} | {r["workers"]} workers, {r["windows"]} '
                         f'windows, median of {r["repeats"]} | {r["windows_per_s"]:.2f} '
                         'windows/s |')
        elif r['section'] == 'teacher' and r['mode'] == 'storage':
            gb = 1e9
            lines.append(
                f'| teacher | {r["config"]} | storage, {r["setting"]} | '
                f'{r["bytes_per_embedding"]:.0f} B/embedding measured on {r["embeddings"]} '
                f'({r["matrix_bytes_per_embedding"]} B matrix row + index); nuScenes trainval: '
                f'{r["nuscenes_vehicle_bytes"] / gb:.2f} GB for '
                f'{r["nuscenes_assumption"]["vehicle_annotations"]:,} vehicle annotations '
                f'(assumed), {r["nuscenes_all_annotations_bytes"] / gb:.2f} GB if all '
                f'{r["nuscenes_assumption"]["annotations"]:,} annotations |')
        elif r['section'] == 'model' and r['mode'] == 'params':
            per = ', '.join(f'{k} {v / 1e6:.3f} M' for k, v in r['per_module'].items())
            lines.append(f'| model | {r["config"]} | parameters | {r["total"] / 1e6:.3f} M total'
                         f', {r["inference"] / 1e6:.3f} M at inference, semantic head '
                         f'{r["semantic_head"] / 1e6:.3f} M ({per}) |')
        elif r['section'] == 'model':
            shape = 'x'.join(map(str, r['img_shape']))
            lines.append(f'| model | {r["config"]} | {r["mode"]}, batch {r["batch_size"]}, '
                         f'{r["precision"]}, {r["device"]}, imgs {shape}, median of '
                         f'{r["repeats"]} after {r["warmup"]} warm-up | '
                         f'{r["latency_ms"]:.1f} ms, peak {r["peak_mib"]:.0f} MiB '
                         f'({r["memory"]}) |')
        elif r['section'] == 'metric':
            lines.append(f'| metric | {r["config"]} | {r["grid"][0]}x{r["grid"][1]} grid, '
                         f'{r["frames"]} frames, {r["windows"]} random windows, median of '
                         f'{r["repeats"]} | post-processing {r["postprocess_ms_per_window"]:.1f} '
                         f'ms/window, metric {r["metric_ms_per_window"]:.1f} ms/window, '
                         f'compute_metrics {r["compute_metrics_ms"]:.1f} ms |')
        elif r['section'] == 'teacher':
            lines.append(f'| teacher | {r["config"]} | {r["mode"]}: {r["setting"]}, median of '
                         f'{r["repeats"]} | {r["crops_per_s"]:.1f} crops/s |')
    return '\n'.join(lines)
