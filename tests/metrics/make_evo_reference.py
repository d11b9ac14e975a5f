"""Regenerate tests/metrics/data/evo_reference.json with evo 1.38.1 (a reference tool, not a dependency).

Usage (evo installed in its own venv):
    python3 -m venv /tmp/evovenv && /tmp/evovenv/bin/pip install evo==1.38.1
    python tests/metrics/make_evo_reference.py --evo-bin /tmp/evovenv/bin --data ../shared/data/trajectories

Every value in the JSON is what the recorded evo command line printed into its
``--save_results`` archive (stats.json, error_array.npy, alignment_transformation_sim3.npy).
"""

from __future__ import annotations

import argparse
import io
import json
import subprocess
import tempfile
import zipfile
from pathlib import Path

import numpy as np

# name, evo file kind, reference, estimate, RPE frame delta equivalent to 0.5 s at the estimate's rate
# (keyframe-only estimates and the 1.4 Hz amcl poses: 1 frame)
CASES = [
    ("fr1_xyz_rgbdslam", "tum", "freiburg1_xyz-groundtruth.txt", "freiburg1_xyz-rgbdslam.txt", 15),
    ("fr1_xyz_rgbdslam_drift", "tum", "freiburg1_xyz-groundtruth.txt", "freiburg1_xyz-rgbdslam_drift.txt", 15),
    ("fr1_xyz_orb_kf_mono", "tum", "freiburg1_xyz-groundtruth.txt", "freiburg1_xyz-ORB_kf_mono.txt", 1),
    ("fr2_desk_orb", "tum", "fr2_desk_groundtruth.txt", "fr2_desk_ORB.txt", 15),
    ("fr2_desk_orb_kf_mono", "tum", "fr2_desk_groundtruth.txt", "fr2_desk_ORB_kf_mono.txt", 1),
    ("v102", "euroc", "V102_groundtruth.csv", "V102.txt", 5),
    ("kitti00_orb", "kitti", "KITTI_00_gt.txt", "KITTI_00_ORB.txt", 5),
    ("kitti00_sptam", "kitti", "KITTI_00_gt.txt", "KITTI_00_SPTAM.txt", 5),
    ("ros_example_orb", "bag", "ROS_example.bag:groundtruth", "ROS_example.bag:ORB-SLAM", 6),
    ("ros_example_sptam", "bag", "ROS_example.bag:groundtruth", "ROS_example.bag:S-PTAM", 4),
    ("nav2_amcl_odom", "bag2", "nav2_turtlebot.mcap:/amcl_pose", "nav2_turtlebot.mcap:/odom", 1),
]

APE_VARIANTS = {"none": [], "se3": ["-a"], "sim3": ["-as"], "se3_first20": ["-a", "--n_to_align", "20"]}
RELATIONS = {"trans": "trans_part", "rot_deg": "angle_deg"}


def positional(kind: str, ref: str, est: str, data: Path) -> list[str]:
    if kind in ("bag", "bag2"):
        bag, ref_topic = ref.split(":", 1)
        _, est_topic = est.split(":", 1)
        return [kind, str(data / bag), ref_topic, est_topic]
    return [kind, str(data / ref), str(data / est)]


def run(evo_bin: Path, app: str, args: list[str]) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "res.zip"
        cmd = [str(evo_bin / app), *args, "--save_results", str(out), "--no_warnings", "--silent"]
        subprocess.run(cmd, check=True)
        with zipfile.ZipFile(out) as z:
            stats = json.loads(z.read("stats.json"))
            err = np.load(io.BytesIO(z.read("error_array.npy")))
            res = {"stats": stats, "n": len(err)}
            if "alignment_transformation_sim3.npy" in z.namelist():
                res["sim3"] = np.load(io.BytesIO(z.read("alignment_transformation_sim3.npy"))).tolist()
    shown = ["evo_" + app.split("_")[1], *[a.replace(str(DATA) + "/", "") for a in args]]
    res["command"] = " ".join(shown)
    return res


def main() -> None:
    global DATA
    ap = argparse.ArgumentParser()
    ap.add_argument("--evo-bin", type=Path, required=True)
    ap.add_argument("--data", type=Path, required=True)
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "data" / "evo_reference.json")
    a = ap.parse_args()
    DATA = a.data.resolve()
    cases = []
    for name, kind, ref, est, half_s in CASES:
        pos = positional(kind, ref, est, DATA)
        entry: dict = {"name": name, "kind": kind, "ref": ref, "est": est, "ape": {}, "rpe": {}}
        for variant, flags in APE_VARIANTS.items():
            entry["ape"][variant] = {rel: run(a.evo_bin, "evo_ape", [*pos, "-r", evo_rel, *flags]) for rel, evo_rel in RELATIONS.items()}
        deltas = sorted({1, half_s})
        entry["rpe_half_second_delta"] = half_s
        for d in deltas:
            entry["rpe"][str(d)] = {
                rel: run(a.evo_bin, "evo_rpe", [*pos, "-r", evo_rel, "--delta", str(d), "--delta_unit", "f"]) for rel, evo_rel in RELATIONS.items()
            }
        cases.append(entry)
        print(name, entry["ape"]["se3"]["trans"]["n"], entry["ape"]["se3"]["trans"]["stats"]["rmse"], flush=True)
    a.out.write_text(json.dumps({"evo_version": "1.38.1", "cases": cases}, indent=1) + "\n")


DATA = Path()

if __name__ == "__main__":
    main()
