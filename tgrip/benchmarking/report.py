"""Where a benchmark ran and its rows as a Markdown table (``tools/benchmark.py``)."""
import os
import platform

__all__ = ['machine', 'format_table']


# the SIMD flags that change which kernels run (and how floats round), as /proc/cpuinfo names them
ISA_FLAGS = ('sse4_2', 'avx', 'fma', 'avx2', 'avx512f', 'avx512bw', 'avx512dq', 'avx512vl',
             'avx512_vnni', 'avx512_bf16', 'avx_vnni', 'amx_tile', 'amx_bf16', 'amx_int8')


def machine() -> dict:
    """Where a measurement ran: CPU model, its ISA flags (:data:`ISA_FLAGS` present; empty
    where /proc/cpuinfo is missing), ATen's CPU capability, cores, Python, torch and its
    threads, the accelerator if any."""
    import torch
    model, flags = None, set()
    try:
        with open('/proc/cpuinfo') as f:
            for ln in f:  # the first CPU's lines
                if ln.startswith('model name') and model is None:
                    model = ln.split(':', 1)[1].strip()
                elif ln.startswith('flags') and not flags:
                    flags = set(ln.split(':', 1)[1].split())
    except OSError:
        pass
    info = dict(cpu=model or platform.processor() or platform.machine(),
                isa=[f for f in ISA_FLAGS if f in flags],
                aten_capability=torch.backends.cpu.get_cpu_capability(), cores=os.cpu_count(),
                python=platform.python_version(), torch=torch.__version__,
                torch_threads=torch.get_num_threads())
    acc = getattr(torch, 'accelerator', None)
    if acc is not None and acc.is_available():
        dev = acc.current_accelerator()
        names = getattr(getattr(torch, dev.type), 'get_device_name', None)
        info['accelerator'] = names(0) if names else dev.type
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
        elif r['section'] == 'model' and r['mode'] == 'train_step' and 'gather' in r:
            lines.append(f'| model | {r["config"]} | one training step, batch '
                         f'{r["batch_size"]}, {r["device"]}, imgs {r["img_hw"][0]}x'
                         f'{r["img_hw"][1]}, BEV {r["bev_size"][0]}x{r["bev_size"][1]}, '
                         f'deformable-attention gather: {r["gather"]} | median '
                         f'{r["latency_ms"]:.0f} ms = {r["ratio"]:.2f}x the embedding_bag '
                         f'backward (rounds {r["rounds_ms"]} ms, interleaved) |')
        elif r['section'] == 'model' and r['mode'] == 'train_step' and 'history' in r:
            lines.append(f'| model | {r["config"]} | one training step, batch '
                         f'{r["batch_size"]}, {r["device"]}, imgs {r["img_hw"][0]}x'
                         f'{r["img_hw"][1]}, BEV {r["bev_size"][0]}x{r["bev_size"][1]}, '
                         f'past frames: {r["history"]} | median {r["latency_ms"]:.0f} ms = '
                         f'{r["ratio"]:.2f}x without it (rounds {r["rounds_ms"]} ms, '
                         'interleaved) |')
        elif r['section'] == 'model' and r['mode'] == 'train_step' and 'breakdown' in r:
            parts = ', '.join(f'{k} {v:.0f}' for k, v in r['parts_ms'].items())
            lines.append(f'| model | {r["config"]} | one training step, batch '
                         f'{r["batch_size"]}, {r["device"]}, imgs {r["img_hw"][0]}x'
                         f'{r["img_hw"][1]}, BEV {r["bev_size"][0]}x{r["bev_size"][1]} | median '
                         f'{r["latency_ms"]:.0f} ms (forward {r["forward_ms"]:.0f}: {parts}; '
                         f'backward {r["backward_ms"]:.0f}), {r["per_window_ms"]:.0f} ms a '
                         f'window = {r["per_window_ratio"]:.2f}x batch '
                         f'{r["base_batch_size"]}\'s (rounds {r["rounds_ms"]} ms, interleaved) |')
        elif r['section'] == 'model' and r['mode'] == 'train_step':
            lines.append(f'| model | {r["config"]} | one training step, batch '
                         f'{r["batch_size"]}, {r["device"]}, imgs {r["img_hw"][0]}x'
                         f'{r["img_hw"][1]}, BEV {r["bev_size"][0]}x{r["bev_size"][1]}, '
                         f'with_cp={r["with_cp"]} | {r["latency_ms"]:.0f} ms, peak '
                         f'{r["peak_mib"]:.0f} MiB ({r["memory"]}) |')
        elif r['section'] == 'model':
            shape = 'x'.join(map(str, r['img_shape']))
            variant = '' if r.get('variant', 'eager') == 'eager' else f', {r["variant"]}'
            first = r['mode'] == 'network' and r.get('variant', 'eager') == 'eager'
            ratio = '' if first or 'ratio_to_network' not in r else \
                f', {r["ratio_to_network"]:.2f}x network'
            what = 'streaming (per frame, window full)' if r['mode'] == 'streaming' \
                else r['mode']
            if 'max_diff_over_std' in r:  # a variant's outputs against eager's
                ratio += ', outputs within ' + ' / '.join(
                    f'{k} {v:.1e}' for k, v in r['max_diff_over_std'].items()) + \
                    ' of std (max |diff| / std)'
            lines.append(f'| model | {r["config"]} | {what}, batch {r["batch_size"]}, '
                         f'{r["precision"]}{variant}, {r["device"]}, imgs {shape}, median of '
                         f'{r["repeats"]} interleaved after {r["warmup"]} warm-up | '
                         f'{r["latency_ms"]:.1f} ms{ratio}, peak {r["peak_mib"]:.0f} MiB '
                         f'({r["memory"]}) |')
        elif r['section'] == 'metric':
            lines.append(f'| metric | {r["config"]} | {r["grid"][0]}x{r["grid"][1]} grid, '
                         f'{r["frames"]} frames, {r["windows"]} random windows, median of '
                         f'{r["repeats"]} | post-processing {r["postprocess_ms_per_window"]:.1f} '
                         f'ms/window, metric {r["metric_ms_per_window"]:.1f} ms/window, '
                         f'compute_metrics {r["compute_metrics_ms"]:.1f} ms |')
        elif r['section'] == 'contention':
            lines.append(f'| contention | {r["config"]} | training step, {r["setting"]} '
                         f'({r["threads_idle"]} threads), median of {r["rounds"]} interleaved '
                         f'rounds of {r["steps"]} steps | idle {r["idle_s"]:.2f} s, beside one '
                         f'busy process {r["busy_s"]:.2f} s ({r["busy_over_idle"]:.2f}x) |')
        elif r['section'] == 'backends' and 'error' in r:
            lines.append(f'| backends | {r.get("config", "")} | {r["backend"]}, {r["mode"]} | '
                         f'error: {r["error"]} |')
        elif r['section'] == 'backends':
            what = 'streaming (per frame, window full)' if r['mode'] == 'streaming' \
                else 'network (full window)'
            ratio = '' if r['backend'] == 'torch' or 'ratio' not in r else \
                f', {r["ratio"]:.2f}x torch'
            lines.append(f'| backends | {r.get("config", "")} | {r["backend"]}: {what}, batch 1, '
                         f'fp32, imgs {r["img"][0]}x{r["img"][1]} ({r["inputs"]}), '
                         f'{r["threads"]} thread(s), median of {r["repeats"]} after '
                         f'{r["warmup"]} warm-up, own process | {1000 * r["median_s"]:.1f} ms'
                         f'{ratio}, peak RSS {r["peak_rss_mib"]:.0f} MiB |')
        elif r['section'] == 'teacher':
            lines.append(f'| teacher | {r["config"]} | {r["mode"]}: {r["setting"]}, median of '
                         f'{r["repeats"]} | {r["crops_per_s"]:.1f} crops/s |')
    return '\n'.join(lines)
