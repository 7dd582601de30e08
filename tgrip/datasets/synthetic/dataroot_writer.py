"""The writer of one demo dataroot: it simulates a scene (:mod:`.scenario`), renders its six
cameras from the same 3D boxes (:mod:`.renderer`), derives visibility and lidar counts from what
was drawn, writes the images and sweeps, and records the nuScenes tables (:mod:`.writer`);
:meth:`DatarootWriter.finish` adds the maps, the tables and the arguments file. Checking the
arguments and running the scenes in order is :mod:`.demo_generator`'s.
"""
import datetime
import json
import os
import os.path as osp
from collections import Counter
from typing import Dict, List

import numpy as np

from .geom import quat_to_matrix, yaw_quat
from .lidar import synthesize_sweep
from .renderer import Camera, GroundTexture, build_faces, render_sample, visibility_token
from .rig import CAMERA_CHANNELS, LIDAR_CHANNEL, RIG, camera_intrinsic, image_size
from .scenario import RENDER_RADIUS, build_scenario
from .writer import Tables, make_token, write_jpeg, write_pcd_bin, write_png

__all__ = ['DatarootWriter', 'VERSION', 'ARGS_FILE', 'LOCATIONS']

VERSION = 'v1.0-mini'
# The real locations of the mini scenes (log.location; one map record per location).
LOCATIONS = {
    'scene-0061': 'singapore-onenorth', 'scene-0103': 'boston-seaport',
    'scene-0553': 'boston-seaport', 'scene-0655': 'boston-seaport',
    'scene-0757': 'boston-seaport', 'scene-0796': 'singapore-queenstown',
    'scene-0916': 'singapore-queenstown', 'scene-1077': 'singapore-hollandvillage',
    'scene-1094': 'singapore-hollandvillage', 'scene-1100': 'singapore-hollandvillage',
}
LIDAR_PTS_PER_FULLRES_PIXEL = 0.012  # ~500 points on a car 10 m away
MAP_RES = 0.1                        # m / pixel, the devkit's default map resolution
BASE_TIMESTAMP = 1532402927647951    # 2018-07-24, like the first mini log
ARGS_FILE = 'tgrip_demo_args.json'   # the generation arguments, beside v1.0-mini/


def _log_name(location: str, t0_us: int):
    """(logfile, vehicle, date) of a log at ``location`` starting at ``t0_us``, as nuScenes
    names them (local time of the city)."""
    boston = location.startswith('boston')
    tz = datetime.timezone(datetime.timedelta(hours=-4 if boston else 8))
    dt = datetime.datetime.fromtimestamp(t0_us / 1e6, tz)
    vehicle = 'n008' if boston else 'n015'
    return (f'{vehicle}-{dt:%Y-%m-%d-%H-%M-%S}{"-0400" if boston else "+0800"}', vehicle,
            f'{dt:%Y-%m-%d}')


class DatarootWriter:
    """Simulates, renders and writes scenes one by one into ``root``; ``finish`` adds the maps,
    the tables and the arguments file."""

    CHANNELS = CAMERA_CHANNELS + (LIDAR_CHANNEL,)

    def __init__(self, root: str, samples: int, seed: int, image_scale: float,
                 make_dirs: bool = True):
        self.root, self.samples, self.seed, self.scale = root, samples, seed, image_scale
        self.tables = Tables()
        self.width, self.height = image_size(image_scale)
        self.cams = [Camera(ch, image_scale) for ch in CAMERA_CHANNELS]
        for ch in self.CHANNELS:
            self.tables.add('sensor', token=Tables.sensor_token(ch), channel=ch,
                            modality=RIG[ch].modality)
            if make_dirs:
                os.makedirs(osp.join(root, 'samples', ch))
        if make_dirs:
            os.makedirs(osp.join(root, 'maps'))
        self.R_el = quat_to_matrix(RIG[LIDAR_CHANNEL].rotation)
        self.t_el = np.asarray(RIG[LIDAR_CHANNEL].translation)
        self.by_category: Counter = Counter()
        self.vis_counts: Counter = Counter()
        self.instances: Dict[str, dict] = {}
        self.fully_hidden: List[str] = []
        self.maps: Dict[str, dict] = {}   # location -> {'logs': [...], 'masks': [(ix, iy, m)]}
        self.n_images = self.n_sweeps = 0

    def tok(self, *key) -> str:
        return make_token(self.seed, *key)

    def merge(self, part: dict) -> None:
        """Add what :func:`~.demo_generator._scene_part` recorded for one scene (call in
        scene order)."""
        for table, rows in part['rows'].items():
            self.tables.tables[table].extend(rows)
        self.by_category.update(part['by_category'])
        self.vis_counts.update(part['vis_counts'])
        self.instances.update(part['instances'])
        self.fully_hidden.extend(part['fully_hidden'])
        for location, entry in part['maps'].items():
            mine = self.maps.setdefault(location, {'logs': [], 'masks': []})
            mine['logs'].extend(entry['logs'])
            mine['masks'].extend(entry['masks'])
        self.n_images += part['n_images']
        self.n_sweeps += part['n_sweeps']

    def scene(self, si: int, name: str) -> int:
        """Simulate, render and record scene number ``si``; returns its number of agents."""
        seed, samples, tables = self.seed, self.samples, self.tables
        location = LOCATIONS[name]
        t0 = BASE_TIMESTAMP + (seed % 365) * 86_400_000_000 + si * 3_600_000_000
        scn = build_scenario(name, location, np.random.default_rng([seed, si]), samples, t0)
        ground = GroundTexture(scn.road, scn.extent, res=MAP_RES)
        logfile, vehicle, date = _log_name(location, t0)
        log_token = self.tok('log', si)
        tables.add('log', token=log_token, logfile=logfile, vehicle=vehicle,
                   date_captured=date, location=location)
        entry = self.maps.setdefault(location, {'logs': [], 'masks': []})
        entry['logs'].append(log_token)
        entry['masks'].append((int(round(ground.x0 / MAP_RES)), int(round(ground.y0 / MAP_RES)),
                               ground.drivable))
        cs_tokens = {}
        for ch in self.CHANNELS:      # one calibrated_sensor set per log, as in nuScenes
            cs_tokens[ch] = self.tok('calibrated_sensor', si, ch)
            calib = RIG[ch]
            tables.add('calibrated_sensor', token=cs_tokens[ch],
                       sensor_token=Tables.sensor_token(ch),
                       translation=list(calib.translation), rotation=list(calib.rotation),
                       camera_intrinsic=(camera_intrinsic(ch, self.scale).tolist()
                                         if calib.modality == 'camera' else []))
        scene_token = self.tok('scene', si)
        sample_tokens = [self.tok('sample', si, i) for i in range(samples)]
        sd_tokens = {ch: [self.tok('sample_data', si, i, ch) for i in range(samples)]
                     for ch in self.CHANNELS}
        ann_tokens = {(k, i): self.tok('sample_annotation', si, ag.key, i)
                      for k, ag in enumerate(scn.agents) for i in range(samples)
                      if ag.annotated[i]}
        per_ann = {}
        for i in range(samples):
            ts = int(scn.timestamps[i])
            tables.add('sample', token=sample_tokens[i], timestamp=ts, scene_token=scene_token,
                       prev=sample_tokens[i - 1] if i > 0 else '',
                       next=sample_tokens[i + 1] if i + 1 < samples else '',
                       data={ch: sd_tokens[ch][i] for ch in self.CHANNELS})
            images, points, per_obj = self._render(scn, i, ground, si)
            # one ego pose per sample_data (the same pose: the sensors fire together here)
            for ch in self.CHANNELS:
                ego_token = self.tok('ego_pose', si, i, ch)
                tables.add('ego_pose', token=ego_token, timestamp=ts,
                           rotation=[float(v) for v in scn.ego_rotation[i]],
                           translation=[float(v) for v in scn.ego_translation[i]])
                is_cam = ch != LIDAR_CHANNEL
                fname = f'samples/{ch}/{logfile}__{ch}__{ts}' + ('.jpg' if is_cam else '.pcd.bin')
                tables.add('sample_data', token=sd_tokens[ch][i], sample_token=sample_tokens[i],
                           ego_pose_token=ego_token, calibrated_sensor_token=cs_tokens[ch],
                           timestamp=ts, fileformat='jpg' if is_cam else 'pcd',
                           is_key_frame=True, height=self.height if is_cam else 0,
                           width=self.width if is_cam else 0, filename=fname,
                           prev=sd_tokens[ch][i - 1] if i > 0 else '',
                           next=sd_tokens[ch][i + 1] if i + 1 < samples else '')
                if is_cam:
                    write_jpeg(osp.join(self.root, fname), images[CAMERA_CHANNELS.index(ch)])
                    self.n_images += 1
                else:
                    write_pcd_bin(osp.join(self.root, fname), points)
                    self.n_sweeps += 1
            for k, rec in per_obj.items():
                if scn.agents[k].annotated[i]:
                    per_ann[(k, i)] = rec
                    self.vis_counts[rec['visibility_token']] += 1
                    if rec['hidden']:
                        self.fully_hidden.append(ann_tokens[(k, i)])
        self._annotations(scn, si, sample_tokens, ann_tokens, per_ann)
        tables.add('scene', token=scene_token, log_token=log_token, nbr_samples=samples,
                   first_sample_token=sample_tokens[0], last_sample_token=sample_tokens[-1],
                   name=name, description=f'Synthetic demo scene ({len(scn.agents)} agents), '
                                          f'{location}, seed {seed}.')
        return len(scn.agents)

    def _render(self, scn, i: int, ground: GroundTexture, si: int):
        """Images, lidar points and {agent index: visibility / lidar record} of sample i."""
        t_ego = scn.ego_translation[i]
        R_ge = quat_to_matrix(scn.ego_rotation[i])
        agents = scn.agents
        drawn = [k for k, ag in enumerate(agents)
                 if np.linalg.norm(ag.xy[i] - t_ego[:2]) <= RENDER_RADIUS]
        centers = np.array([agents[k].translation(i) for k in drawn]).reshape(-1, 3)
        yaws = np.array([agents[k].yaw[i] for k in drawn])
        sizes = np.array([agents[k].size for k in drawn]).reshape(-1, 3)
        faces = build_faces([agents[k].parts for k in drawn], centers, yaws, sizes)
        images, visible, alone = render_sample(self.cams, R_ge, t_ego, faces, ground)
        vis_px, alone_px = visible.sum(1), alone.sum(1)     # summed over the six cameras
        counts = np.zeros(len(drawn), np.int64)
        per_obj = {}
        for j, k in enumerate(drawn):
            if agents[k].annotated[i] and vis_px[j] > 0:
                # lidar returns scale with the visible area (full-resolution pixels)
                counts[j] = int(np.clip(round(LIDAR_PTS_PER_FULLRES_PIXEL * vis_px[j]
                                              / self.scale ** 2), 1, 4000))
            frac = vis_px[j] / alone_px[j] if alone_px[j] > 0 else 0.0
            per_obj[k] = {'visibility_token': visibility_token(frac),
                          'num_lidar_pts': int(counts[j]),
                          'hidden': bool(alone_px[j] > 0 and vis_px[j] == 0)}
        points = synthesize_sweep(R_ge @ self.R_el, t_ego + R_ge @ self.t_el, centers, yaws,
                                  sizes, counts, np.random.default_rng([self.seed, si, i, 7]))
        return images, points, per_obj

    def _annotations(self, scn, si, sample_tokens, ann_tokens, per_ann) -> None:
        """instance + sample_annotation records; chains link consecutive annotations of an
        instance, across an annotation gap too. Agents never annotated get no instance."""
        for k, ag in enumerate(scn.agents):
            idx = [i for i in range(self.samples) if ag.annotated[i]]
            if not idx:
                continue
            inst_tok = self.tok('instance', si, ag.key)
            toks = [ann_tokens[(k, i)] for i in idx]
            self.tables.add('instance', token=inst_tok,
                            category_token=Tables.category_token(ag.category),
                            nbr_annotations=len(idx), first_annotation_token=toks[0],
                            last_annotation_token=toks[-1])
            self.instances[inst_tok] = {'category': ag.category, 'scene': scn.name,
                                        'key': ag.key, 'colors': ag.signature_colors}
            for n, i in enumerate(idx):
                rec = per_ann[(k, i)]   # annotated agents are within the render radius
                self.tables.add(
                    'sample_annotation', token=toks[n], sample_token=sample_tokens[i],
                    instance_token=inst_tok, visibility_token=rec['visibility_token'],
                    attribute_tokens=[Tables.attribute_token(ag.attribute)],
                    translation=ag.translation(i), size=[float(v) for v in ag.size],
                    rotation=[float(v) for v in yaw_quat(float(ag.yaw[i]))],
                    prev=toks[n - 1] if n > 0 else '',
                    next=toks[n + 1] if n + 1 < len(idx) else '',
                    num_lidar_pts=rec['num_lidar_pts'], num_radar_pts=0)
                self.by_category[ag.category] += 1

    def finish(self, args: dict) -> None:
        for location, entry in sorted(self.maps.items()):
            token = self.tok('map', location)
            fname = f'maps/{token}.png'
            write_png(osp.join(self.root, fname), _map_mask(entry['masks']))
            self.tables.add('map', token=token, log_tokens=entry['logs'],
                            category='semantic_prior', filename=fname)
        self.tables.write(osp.join(self.root, VERSION))
        with open(osp.join(self.root, ARGS_FILE), 'w', encoding='utf-8') as f:
            json.dump(args, f, indent=1, sort_keys=True)
            f.write('\n')


def _map_mask(masks) -> np.ndarray:
    """Union of the drivable masks (ix, iy, (H, W) uint8) of one location's scenes, as a devkit
    map mask: the devkit maps global (x, y) to pixel (x / res, H - y / res), origin (0, 0)."""
    H = max(iy + m.shape[0] for ix, iy, m in masks)
    W = max(ix + m.shape[1] for ix, iy, m in masks)
    mask = np.zeros((H, W), np.uint8)
    for ix, iy, m in masks:
        rows = slice(H - iy - m.shape[0], H - iy)
        cols = slice(ix, ix + m.shape[1])
        np.maximum(mask[rows, cols], m[::-1], out=mask[rows, cols])
    return mask
