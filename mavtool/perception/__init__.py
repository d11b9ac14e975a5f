"""Obstacle perception: the pipeline above detection (:mod:`mavtool.detect`) and tracking
(:mod:`mavtool.track`).

- :mod:`.params`: :class:`~.params.ObstacleParams`, the detection and tracking parameters together.
- :mod:`.step`: the detect -> track step of one camera (:class:`~.step.ObstaclePerception`), used
  by ``mavtool detect`` over logs and by the planner's closed loop (:mod:`mavtool.plan.perception`).
- :mod:`.sources`: the depth topic, camera intrinsics and camera poses of a log.
- :mod:`.obstacle_truth`: the obstacle ground truth of a log (truth topic names, markers, mocap bodies).
- :mod:`.run`: ``mavtool detect`` over a log (:func:`~.run.run_detection`: reading ahead, the
  loop, the evaluation) and its result :class:`~.run.DetectionRun` (``to_dict``: the ``--json``).
- :mod:`.facade_errors`, :mod:`.track_errors`: the evaluation against the truth (Fig. 5-7,
  Table 5-1); :mod:`.detection_gates`: its pass/fail bounds.
- :mod:`.plots`, :mod:`.marker_log`: the PNG plots and the arrays of the ``--mcap-out`` MarkerArray log.
"""
