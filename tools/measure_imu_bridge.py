"""Bridged IMU vs the true IMU across gaps cut into gap-free real trajectories (the imu.bridge_max_gap_s choice).

Run from the repository root: python tools/measure_imu_bridge.py (about 2 minutes on one core); it prints the
figures of REPRODUCE.md section 10 as JSON.
"""

import dataclasses
import json

import numpy as np

from paper_repro.config import load_experiment
from paper_repro.imu import fit_trajectory
from paper_repro.tum.files import read_groundtruth

cfg = load_experiment("experiments/base.toml").imu
names = ["fr1_360", "fr1_room", "fr3_long_office_household", "fr2_xyz", "fr2_360_kidnap", "fr3_walking_xyz"]
Ls = [0.2, 0.3, 0.5, 0.75, 1.0, 1.5, 2.0, 3.0]
res = {L: [] for L in Ls}
for n in names:
    tr = read_groundtruth(f"../shared/tum/trajectories/{n}-groundtruth.txt")
    t = tr.timestamps_s
    ref = fit_trajectory(tr, dataclasses.replace(cfg, max_gap_s=1e9))
    assert len(ref) == 1
    ref = ref[0]
    for L in Ls:
        rng = np.random.default_rng(0)
        for c in rng.uniform(t[0] + 2, t[-1] - 2 - L, 15):
            keep = (t <= c) | (t >= c + L)
            cut = tr.slice(keep)
            fit = [
                s for s in fit_trajectory(cut, dataclasses.replace(cfg, max_gap_s=L + 1.0)) if s.start_s <= c <= s.end_s
            ][0]
            a, b = t[keep][t[keep] <= c][-1], t[keep][t[keep] >= c + L][0]
            q = np.arange(np.ceil((a - cfg.edge_trim_s) * 100), np.floor((b + cfg.edge_trim_s) * 100) + 1) / 100
            g = np.asarray(cfg.gravity_world)

            def imu(s, q=q, g=g):
                return s.rotations(q).inv().apply(s.accelerations_mps2(q) - g), s.body_rates_radps(q)

            fa, fg = imu(fit)
            ra, rg = imu(ref)
            ea = np.sqrt(np.mean(np.sum((fa - ra) ** 2, 1) / 3))
            eg = np.sqrt(np.mean(np.sum((fg - rg) ** 2, 1) / 3))
            # 10 Hz pair motion error inside the gap
            f10 = np.arange(a, b, 0.1)
            pf, pr = fit.positions_m(f10), ref.positions_m(f10)
            dt = np.linalg.norm(np.diff(pf, axis=0) - np.diff(pr, axis=0), axis=1)
            res[L].append((ea, eg, float(np.sqrt(np.mean(dt**2))) if len(dt) else 0.0))
out = {}
for L in Ls:
    r = np.array(res[L])
    out[L] = dict(
        acc_rms_med=float(np.median(r[:, 0])),
        acc_rms_p90=float(np.percentile(r[:, 0], 90)),
        gyro_rms_med=float(np.median(r[:, 1])),
        gyro_rms_p90=float(np.percentile(r[:, 1], 90)),
        step_trans_rms_mm_med=1000 * float(np.median(r[:, 2])),
        n=len(r),
    )
    print(L, {k: round(v, 3) for k, v in out[L].items()})
print(json.dumps(out, indent=1))
