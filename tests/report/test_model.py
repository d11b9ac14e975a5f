"""Task: hashable, picklable, ordered as summaries list it."""

from __future__ import annotations

import pickle

from mavtool.report.model import Task, make_params


def test_params_sorted_hashable_and_round_trip() -> None:
    t = Task("vio-eval", "V1_02", "S-MSCKF", 3, (("gt", "g.txt"), ("estimate", "e.txt")),
             make_params({"n_align": None, "align": "posyaw", "set": ["a=1", "b=2"]}))
    assert [k for k, _ in t.params] == ["align", "n_align", "set"]
    assert t.params_dict() == {"align": "posyaw", "n_align": None, "set": ("a=1", "b=2")}
    assert hash(t) == hash(pickle.loads(pickle.dumps(t)))
    assert pickle.loads(pickle.dumps(t)) == t


def test_sort_key_orders_by_evaluation_estimator_dataset_trial() -> None:
    ts = [Task("vio-eval", "V2", "B", 1), Task("allan", "still"), Task("vio-eval", "V1", "B", 10),
          Task("vio-eval", "V1", "B", 2), Task("vio-eval", "V1", "A", None), Task("vio-eval", "V1", "A", 0)]
    got = [(t.evaluation, t.estimator, t.dataset, t.trial) for t in sorted(ts, key=Task.sort_key)]
    assert got == [("allan", None, "still", None), ("vio-eval", "A", "V1", None), ("vio-eval", "A", "V1", 0),
                   ("vio-eval", "B", "V1", 2), ("vio-eval", "B", "V1", 10), ("vio-eval", "B", "V2", 1)]
