"""tools/create_semantic_gt.py and the cache: content, resumability, atomicity, distributed."""
import hashlib
import json
import os
import os.path as osp
import shutil
import subprocess
import sys

import mmengine
import numpy as np
import pytest
import torch
from PIL import Image

from conftest import REPO_ROOT
from tests.fixtures.teacher_fixtures import (TINY_TEACHER, demo_cache, load_tool, result_bytes,
                                             store_of, tool_args)
from tgrip.registry import TEACHERS
from tgrip.teachers import (SemanticCache, SemanticCacheError, SemanticCacheWriter,
                            TeacherMismatchError, plan_sample, square_crop)


@pytest.fixture(scope='module')
def cache_root(tmp_path_factory, demo_dataroot):
    return demo_cache(tmp_path_factory, demo_dataroot)


@pytest.fixture(scope='module')
def cache(cache_root):
    return SemanticCache(store_of(cache_root))


@pytest.fixture(scope='module')
def infos(demo_dataroot):
    return [i for split in ('train', 'val') for i in mmengine.load(
        osp.join(demo_dataroot, f'tgrip_infos_{split}.pkl'))['data_list']]


def test_cache_holds_every_kept_vehicle_once(cache, infos, demo_dataroot):
    m = cache.manifest
    assert m['status'] == 'complete' and m['dtype'] == 'float16' and m['embed_dim'] == 32
    assert cache.identity == TEACHERS.get('OpenCLIPImageTeacher').describe(
        **{k: v for k, v in TINY_TEACHER.items() if k != 'type'})['identity']
    assert cache.embeddings.dtype == np.float16 and isinstance(cache.embeddings, np.memmap)
    # sources: the infos paths and hashes
    assert set(m['sources']) == {'train', 'val'}
    assert m['sources']['train']['path'] == osp.join(demo_dataroot, 'tgrip_infos_train.pkl')
    assert len(m['sources']['val']['sha256']) == 64
    vehicles = {a['token'] for i in infos for a in i['anns']
                if a['category'].startswith('vehicle.')}
    excluded = cache.excluded()
    reasons = {e['ann_token']: e['reason'] for e in excluded}
    emb, found = cache.lookup(sorted(vehicles))
    stored = {t for t, f in zip(sorted(vehicles), found) if f}
    assert stored.isdisjoint(reasons) and stored | set(reasons) == vehicles
    assert len(stored) == cache.num_embeddings and cache.num_samples == len(infos)
    assert set(reasons.values()) <= {'visibility', 'no_camera', 'empty_crop'}
    vis = {a['token']: a['visibility'] for i in infos for a in i['anns']}
    assert all((vis[t] < 2) == (r == 'visibility') for t, r in reasons.items())
    assert m['counts']['excluded'] == {r: list(reasons.values()).count(r)
                                       for r in set(reasons.values())}
    torch.testing.assert_close(torch.from_numpy(np.linalg.norm(emb[found], axis=1)),
                               torch.ones(int(found.sum())), atol=2e-3, rtol=0)
    # per-sample access agrees with lookup
    for info in infos[:4]:
        per = cache.get(info['token'])
        want = [a['token'] for a in info['anns'] if a['token'] in stored]
        assert list(per) == want
        if want:
            np.testing.assert_array_equal(np.stack(list(per.values())), cache.lookup(want)[0])
    assert cache.get('not-a-sample') == {}
    e, f = cache.lookup([None, '', 'x' * 200, 'deadbeef'])
    assert not f.any() and not e.any()
    # the background text embedding of the same model, unit norm
    assert cache.text_prompts[0] == 'Empty background with no objects'
    assert abs(np.linalg.norm(cache.text_embedding()) - 1) < 2e-3
    assert m['bytes']['per_embedding'] == pytest.approx(cache.total_bytes / cache.num_embeddings,
                                                        abs=0.01)


def test_lookup_of_many_tokens(cache):
    """One vectorised lookup of many (repeated, shuffled) tokens returns each token's own row.
    (Its speed is not asserted here: wall-clock checks fail on a loaded machine.)"""
    tokens = [t.decode() for t in cache.arrays['ann_tokens']] * 20
    order = np.random.default_rng(0).permutation(len(tokens))
    emb, found = cache.lookup([tokens[i] for i in order])
    assert found.all()
    rows = order % len(cache.arrays['ann_tokens'])
    np.testing.assert_array_equal(emb, np.asarray(cache.embeddings[rows], np.float32))


def test_recomputed_embedding_equals_cached(cache, infos, demo_dataroot):
    """Independently: plan one sample, crop with PIL, encode with a fresh teacher."""
    teacher = TEACHERS.build(dict(TINY_TEACHER))
    info = max(infos, key=lambda i: len(cache.get(i['token'])))
    rows, _ = plan_sample(info, min_visibility=2)
    crops = []
    for row in rows[:6]:
        img = Image.open(osp.join(demo_dataroot, info['cams'][row['cam']]['img_path']))
        crops.append(square_crop(img.convert('RGB'), row['box'], 'pad', teacher.pad_fill))
    fresh = teacher.encode_images(crops).numpy()
    cached, found = cache.lookup([r['ann_token'] for r in rows[:6]])
    assert found.all() and len(rows) >= 3
    cos = (fresh * cached).sum(1) / np.linalg.norm(cached, axis=1)
    assert cos.min() > 0.999, cos


def test_killed_run_resumes_to_the_same_bytes(tmp_path, cache_root, demo_dataroot, monkeypatch):
    tool = load_tool('create_semantic_gt')
    root = str(tmp_path / 'cache')
    store = store_of(root)
    calls = {'n': 0}
    original = SemanticCacheWriter.write_shard

    def dying(self, *args, **kwargs):
        if calls['n'] == 2:
            raise KeyboardInterrupt('simulated kill after 2 shards')
        calls['n'] += 1
        return original(self, *args, **kwargs)

    monkeypatch.setattr(SemanticCacheWriter, 'write_shard', dying)
    with pytest.raises(KeyboardInterrupt):
        tool.main(tool_args(demo_dataroot, root))
    monkeypatch.setattr(SemanticCacheWriter, 'write_shard', original)
    shards = sorted(os.listdir(osp.join(store, 'shards')))
    assert shards == ['train-00000.npz', 'train-00001.npz']
    with pytest.raises(SemanticCacheError, match='incomplete'):
        SemanticCache(store)  # a building store is never read
    # what a SIGKILL during a write leaves: a temporary file, and (had a writer not renamed
    # atomically) a truncated shard under its final name; neither may be used
    with open(osp.join(store, 'shards', '.tmp-train-00002.npz.999'), 'wb') as f:
        f.write(b'PK\x03\x04 half a shard')
    with open(osp.join(store, 'shards', 'train-00002.npz'), 'wb') as f:
        f.write(b'PK\x03\x04 half a shard')
    summary = tool.main(tool_args(demo_dataroot, root))
    assert summary['status'] == 'built'
    total = SemanticCache(store).num_embeddings
    first_two = sum(s['rows'] for s in SemanticCache(store).manifest['shards'][:2])
    assert summary['new_crops'] == total - first_two  # finished shards were not redone
    assert not osp.exists(osp.join(store, 'shards'))
    assert not [n for n in os.listdir(store) if n.startswith('.tmp-')]
    assert result_bytes(store) == result_bytes(store_of(cache_root))
    # a rerun of a complete store does nothing
    before = result_bytes(store)
    assert tool.main(tool_args(demo_dataroot, root))['status'] == 'complete'
    assert result_bytes(store) == before


def test_other_build_settings_are_refused(tmp_path, cache_root, demo_dataroot):
    tool = load_tool('create_semantic_gt')
    root = tmp_path / 'cache'
    os.makedirs(root)
    shutil.copytree(store_of(cache_root), store_of(root))
    with pytest.raises(TeacherMismatchError) as err:
        tool.main(tool_args(demo_dataroot, str(root), '--min-visibility', '3'))
    assert "'min_visibility': 2" in str(err.value) and "'min_visibility': 3" in str(err.value)
    summary = tool.main(tool_args(demo_dataroot, str(root), '--min-visibility', '3',
                                  '--crop-mode', 'stretch', '--overwrite'))
    assert summary['status'] == 'built'
    m = SemanticCache(store_of(root)).manifest
    assert m['build']['min_visibility'] == 3 and m['build']['crop_mode'] == 'stretch'


def test_moved_dataroot_keeps_its_cache(tmp_path, cache_root, demo_dataroot):
    # the same infos bytes under another path (a symlinked dataroot) are the same build
    tool = load_tool('create_semantic_gt')
    root = tmp_path / 'cache'
    os.makedirs(root)
    shutil.copytree(store_of(cache_root), store_of(root))
    before = result_bytes(store_of(root))
    moved = tmp_path / 'elsewhere'
    os.symlink(demo_dataroot, moved)
    assert tool.main(tool_args(str(moved), str(root)))['status'] == 'complete'
    assert result_bytes(store_of(root)) == before
    # a store written while the key still held the infos' paths is the same build
    manifest = osp.join(store_of(root), 'manifest.json')
    with open(manifest) as f:
        m = json.load(f)
    header = {k: m[k] for k in ('format', 'identity', 'embed_dim', 'dtype', 'build', 'sources')}
    m['key'] = hashlib.sha256((json.dumps(header, indent=1, sort_keys=True, ensure_ascii=True)
                               + '\n').encode()).hexdigest()[:20]
    with open(manifest, 'w') as f:
        json.dump(m, f)
    assert tool.main(tool_args(demo_dataroot, str(root)))['status'] == 'complete'
    # other infos bytes are still another build
    infos = osp.join(tmp_path, 'copy')
    shutil.copytree(demo_dataroot, infos, symlinks=True)
    pkl = osp.join(infos, 'tgrip_infos_val.pkl')
    data = mmengine.load(pkl)
    data['data_list'] = data['data_list'][:-1]
    mmengine.dump(data, pkl)
    with pytest.raises(TeacherMismatchError, match='sha256'):
        tool.main(tool_args(infos, str(root)))


def test_text_teacher_cache_needs_no_camera(tmp_path, demo_dataroot):
    tool = load_tool('create_semantic_gt')
    root = str(tmp_path / 'cache')
    tool.main(tool_args(demo_dataroot, root) + ['semantic_teacher.type=OpenCLIPTextTeacher'])
    cache = SemanticCache(osp.join(root, 'text_tgrip-tiny-random_random-init-seed0'))
    assert 'OpenCLIPTextTeacher' in cache.identity
    assert set(cache.manifest['counts']['excluded']) <= {'visibility'}
    car = cache.text_prompts.index('a photo of a car')
    tokens = [t.decode() for t in cache.arrays['ann_tokens']]
    emb, _ = cache.lookup(tokens)
    rows = np.asarray(cache.arrays['text_embeddings'], np.float32)
    assert (np.abs(emb - rows[car]).max(1) == 0).sum() > 0  # cars carry the car prompt


def test_two_process_gloo_run_equals_single_process(tmp_path, cache_root, demo_dataroot):
    root = str(tmp_path / 'dist')
    cmd = [sys.executable, '-m', 'torch.distributed.run', '--nproc_per_node', '2',
           '--master_addr', '127.0.0.1', '--master_port', str(29500 + os.getpid() % 1000),
           osp.join(REPO_ROOT, 'tools', 'create_semantic_gt.py'),
           *tool_args(demo_dataroot, root)[:1], '--launcher', 'pytorch',
           *tool_args(demo_dataroot, root)[1:]]
    env = dict(os.environ, OMP_NUM_THREADS='1', CUDA_VISIBLE_DEVICES='')
    out = subprocess.run(cmd, cwd=str(tmp_path), capture_output=True, text=True, timeout=240,
                         env=env)
    log = out.stdout + out.stderr
    assert out.returncode == 0, log[-4000:]
    assert 'on this rank of 2' in log
    store = store_of(root)
    with open(osp.join(store, 'build_info.json')) as f:
        assert json.load(f)['world_size'] == 2
    assert result_bytes(store) == result_bytes(store_of(cache_root))


def test_unusable_infos_files_are_refused_naming_the_file(tmp_path, demo_dataroot):
    tool = load_tool('create_semantic_gt')
    real = osp.join(demo_dataroot, 'tgrip_infos_train.pkl')
    with open(real, 'rb') as f:
        raw = f.read()
    empty, no_samples, truncated = (str(tmp_path / n) for n in ('empty.pkl', 'none.pkl',
                                                                 'half.pkl'))
    open(empty, 'wb').close()
    mmengine.dump(dict(metainfo=mmengine.load(real)['metainfo'], data_list=[]), no_samples)
    with open(truncated, 'wb') as f:
        f.write(raw[:len(raw) // 2])
    root = tmp_path / 'cache'
    for path, words in ((empty, 'is empty'), (no_samples, 'lists no samples'),
                        (truncated, 'cannot be read')):
        args = tool_args(demo_dataroot, str(root)) + [f'train_dataloader.dataset.ann_file={path}']
        with pytest.raises(ValueError) as err:
            tool.main(args)
        assert path in str(err.value) and words in str(err.value)
    assert not root.exists()  # refused before anything was written


HOLD_LOCK = """
import sys
from tgrip.teachers import CacheBuildLock
CacheBuildLock(sys.argv[1]).acquire()
print('locked', flush=True)
sys.stdin.read()
"""


def test_second_pass_on_a_store_is_refused_until_the_holder_dies(tmp_path, cache_root,
                                                                 demo_dataroot, capsys):
    import socket

    from tgrip.teachers import CacheLockedError
    tool = load_tool('create_semantic_gt')
    root = str(tmp_path / 'cache')
    store = store_of(root)
    holder = subprocess.Popen([sys.executable, '-c', HOLD_LOCK, store], stdin=subprocess.PIPE,
                              stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == 'locked'
        with pytest.raises(CacheLockedError) as err:
            tool.main(tool_args(demo_dataroot, root))
        msg = str(err.value)
        assert f'pid {holder.pid} on host {socket.gethostname()}' in msg and store in msg
        assert not osp.exists(store)  # refused at start: nothing written
    finally:
        holder.kill()  # dies holding the lock: its file and record stay behind
        holder.wait()
    assert osp.isfile(store + '.lock')
    summary = tool.main(tool_args(demo_dataroot, root))
    assert summary['status'] == 'built'
    assert f'left by pid {holder.pid}' in capsys.readouterr().out
    assert not osp.exists(store + '.lock')  # released when the pass ends
    assert result_bytes(store) == result_bytes(store_of(cache_root))
