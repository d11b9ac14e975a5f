"""The report config: its errors name the file and the key; glob, LOG:TOPIC and rpg trials."""

from __future__ import annotations

from pathlib import Path

import pytest

from mavtool.errors import BadInput, ParamError
from mavtool.report.config import load_config


def write(tmp: Path, text: str) -> Path:
    p = tmp / "report.yaml"
    p.write_text(text)
    return p


@pytest.mark.parametrize(("text", "key"), [
    ("datasets: {V1: {gt: g.txt}}\nevaluations: {vio-eval: {estimators: {A: a.txt}}}\nextra: 1\n", "extra"),
    ("datasets: {V1.02: {gt: g.txt}}\nevaluations: {vio-eval: {estimators: {A: a.txt}}}\n", "datasets"),
    ("datasets: {V1: {gt: g.txt}}\nevaluations: {vio-evl: {estimators: {A: a.txt}}}\n", "evaluations.vio-evl"),
    ("datasets: {V1: {gt: g.txt}}\nevaluations: {vio-eval: {params: {align: sim4}, estimators: {A: a.txt}}}\n",
     "evaluations.vio-eval.params.align"),
    ("datasets: {V1: {gt: g.txt}}\nevaluations: {vio-eval: {datasets: [V2], estimators: {A: a.txt}}}\n",
     "evaluations.vio-eval.datasets"),
    ("datasets: {V1: {gt: g.txt}}\nevaluations: {allan: {params: {taus_per_decade: 0}}}\n", "evaluations.allan"),
    ("datasets: {V1: {gt: g.txt}}\nevaluations: {detect: {depth: /d}}\n", "evaluations.detect.depth"),
    ("datasets: {V1: {gt: g.txt}}\nevaluations: {vio-eval: {estimators: {A: a.txt}}}\ngates: 3\n", "gates"),
])
def test_errors_name_the_file_and_the_key(tmp_path: Path, text: str, key: str) -> None:
    cfg = write(tmp_path, text)
    with pytest.raises(ParamError) as exc:
        load_config(cfg)
    msg = str(exc.value)
    assert msg.startswith(f"{cfg}: {key}") and "\n" not in msg


def test_glob_trials_by_the_integer_in_the_name_or_the_sorted_index(tmp_path: Path) -> None:
    (tmp_path / "gt").mkdir()
    (tmp_path / "gt" / "V1_02.txt").write_text("0 0 0 0 0 0 0 1\n")
    runs = tmp_path / "runs"
    runs.mkdir()
    for n in (10, 2, 7):
        (runs / f"est_{n}_V1_02.txt").write_text("x")  # two integers: the last one is the trial
    for s in ("b", "a", "c"):
        (runs / f"other_{s}.txt").write_text("x")
    cfg = write(tmp_path, """
datasets: {V1_02: {gt: gt/V1_02.txt, log: logs/V1_02.bag}}
evaluations:
  vio-eval:
    params: {align: posyaw, n_align: all}
    estimators:
      S-MSCKF: "runs/est_*_{dataset}.txt"
      other: {estimate: "runs/other_*.txt"}
      onboard: "{log}:/vio/odometry"
gates: ["vio-eval.S-MSCKF.V1_02.ate.trans.rmse > 0.3"]
""")
    cfg_doc = load_config(cfg)
    by = {(t.estimator, t.trial): t for t in cfg_doc.tasks}
    assert sorted(k for k in by if k[0] == "S-MSCKF") == [("S-MSCKF", 2), ("S-MSCKF", 7), ("S-MSCKF", 10)]
    assert Path(by["S-MSCKF", 7].inputs_dict()["estimate"]).name == "est_7_V1_02.txt"
    assert Path(by["other", 0].inputs_dict()["estimate"]).name == "other_a.txt"  # no integer: sorted index
    assert Path(by["other", 2].inputs_dict()["estimate"]).name == "other_c.txt"
    onboard = by["onboard", None].inputs_dict()["estimate"]
    assert onboard == f"{tmp_path / 'logs' / 'V1_02.bag'}:/vio/odometry"
    p = by["S-MSCKF", 2].params_dict()
    assert (p["align"], p["n_align"], p["rpe_delta"]) == ("posyaw", None, 0.5)
    assert cfg_doc.gates == ("vio-eval.S-MSCKF.V1_02.ate.trans.rmse > 0.3",)


def test_a_glob_matching_nothing_is_bad_input(tmp_path: Path) -> None:
    cfg = write(tmp_path, "datasets: {V1: {gt: g.txt}}\nevaluations: {vio-eval: {estimators: {A: 'runs/*.txt'}}}\n")
    with pytest.raises(BadInput, match=r"evaluations.vio-eval.estimators.A: 'runs/\*.txt' matches no file"):
        load_config(cfg)


def test_rpg_run_folder_gives_trials_ground_truth_and_eval_cfg(tmp_path: Path) -> None:
    run = tmp_path / "laptop" / "rovio" / "laptop_rovio_MH_01"
    run.mkdir(parents=True)
    (run / "stamped_groundtruth.txt").write_text("x")
    (run / "eval_cfg.yaml").write_text("align_type: posyaw\nalign_num_frames: -1\n")
    for n in (0, 1, 2):
        (run / f"stamped_traj_estimate{n}.txt").write_text("x")
    cfg = write(tmp_path, """
datasets: {MH_01: {log: MH_01.bag}}
evaluations:
  vio-eval:
    params: {rpe_delta: 2, rpe_unit: m}
    estimators: {rovio: {rpg: "laptop/rovio/laptop_rovio_{dataset}"}}
""")
    tasks = load_config(cfg).tasks
    assert [t.trial for t in tasks] == [0, 1, 2]
    assert all(Path(t.inputs_dict()["gt"]) == run / "stamped_groundtruth.txt" for t in tasks)
    p = tasks[0].params_dict()
    assert (p["align"], p["n_align"], p["rpe_delta"], p["rpe_unit"]) == ("posyaw", None, 2.0, "m")


def test_library_evaluations_one_task_per_dataset_with_a_log(tmp_path: Path) -> None:
    (tmp_path / "sizes.yaml").write_text("a: [1, 1, 2]\n")
    cfg = write(tmp_path, """
datasets: {still: imu.csv, V1: {gt: g.txt}, F1: {log: f1.mcap}}
evaluations:
  allan: {datasets: [still], gyro_topic: /imu/gyro, params: {taus_per_decade: 8}}
  detect: {datasets: [F1], set: "detect.t_h=0.4", obstacle_sizes: sizes.yaml}
""")
    tasks = load_config(cfg).tasks
    allan, det = tasks
    assert (allan.evaluation, allan.dataset, allan.estimator, allan.trial) == ("allan", "still", None, None)
    assert allan.params_dict() == {"gyro_topic": "/imu/gyro", "taus_per_decade": 8}
    assert det.params_dict() == {"set": ("detect.t_h=0.4",)}
    assert [r for r, _ in det.inputs] == ["log", "obstacle_sizes"]
