"""Parameters of the obstacle sensing module (detection + tracking), with their defaults.

The thesis (Ch. 5) names the thresholds but prints no values for most of them; the
defaults below are the values stated in the thesis where it gives one (5 cm bins to
5 m, Sec. 5-1-3; D435i intrinsics, Table A-2) and otherwise engineering choices that
are documented next to each field. All lengths are metres, times seconds.

``ObstacleParams`` is the one parameter object the command uses; it nests the
detection and the tracking parameters and loads from YAML::

    detect: {t_h: 0.3, t_w: 0.2}
    track: {gate_prob: 0.999}

and from ``key=value`` overrides such as ``detect.t_h=0.4``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field, fields
from os import PathLike
from typing import Any

import yaml

from mavtool.errors import BadInput
from mavtool.params import load_yaml


@dataclass(frozen=True)
class DetectParams:
    """U-depth detection (SPEC §4).

    Attributes:
        bin_size: depth-bin width of the U-depth map, m (thesis: 5 cm).
        max_depth: far end of the U-depth map, m (thesis: 5 m).
        min_depth: depths below this are invalid, m (D435i minimum range ~0.1-0.3 m).
        depth_scale: metres per unit of 16UC1 depth (realsense: 1 mm).
        t_h: obstacle height threshold T_h of T_POI = f T_h / d_bin, m.
        t_w: obstacle width threshold T_w of T_LINE = f T_w / d_bin, m.
        segment_gap: columns of missing POIs tolerated inside one line segment.
        grow_clusters: a cluster also takes the shorter POI runs connected to its
            segments (an obstacle's oblique sides); False groups only the segments.
        seed_span: with ``grow_clusters``, a cluster without a line segment is kept when
            its column span exceeds T_LINE (obstacles seen corner-on; see
            :func:`mavtool.detect.detector.uboxes`).
        cluster_bin_gap: segments up to this many depth bins apart are grouped.
        row_min_fraction: a depth-image row belongs to the obstacle when at least this
            fraction of the box's columns has a pixel in the depth band (drops flying
            pixels at depth edges).
        row_gap: rows without band pixels bridged inside the obstacle's run of rows;
            band pixels in other runs (a ceiling or floor at the same depth) are dropped.
        remove_floor: drop band pixels below ``floor_z + floor_margin`` in the world
            frame before taking the rows (the floor handling of SPEC §4.4).
        floor_z: height of the floor in the world frame, m (mocap: z = 0).
        floor_margin: pixels lower than this above the floor count as floor, m.
        length_model: 'spec' (SPEC §4.3: l = 2 (d_b - d_t), x_B = d_b, the visible band is
            half the obstacle) or 'width' (the footprint is at least as deep as it is wide:
            l = max(2 (d_b - d_t), w), x_B = d_t + l/2; better for people and square
            obstacles seen corner-on, worse for wide flat ones).
        sigma_p0: depth-independent std of each position axis, m (bin quantisation and
            the half-depth centre model).
        sigma_s0: depth-independent std of the measured width and height, m. Partial
            visibility is modelled by ``edge_sigma`` and ``occluded_depth_sigma``; 0.05 (it was
            0.15) because it also enters var y, z (s_s^2 / 4): fully visible walkers' centres
            move by < 1 cm from frame to frame, and a larger white-noise variance only
            slowed the tracker's velocity at turns (synthetic pedestrians, seeds 0-4).
        disparity_sigma_px: disparity noise, px; with ``baseline`` gives the quadratic
            depth error sigma = d^2 disparity_sigma / (f b) of SPEC §4.5.
        baseline: stereo baseline, m (D435i: 50 mm).
        centre_sigma: extra std of the far edge d_b (hence of x_B and l), m: the back of
            the obstacle is unseen, its centre is assumed half its length behind the front.
            That error is mostly a bias that changes slowly (the tracker sees it as white
            noise): 0.05 (it was 0.2), the frame-to-frame change of d_b on the synthetic
            pedestrians logs being 1-4 cm; 0.2 made the velocity lag walkers' turns.
        sigma_mav: std of the camera position from the pose source, m (Sigma_MAV).
        occluded_depth_sigma: extra std of the near edge d_t (so of the length l, not of x_B)
            of a box whose left or right edge is cut by a nearer obstacle, m
            (:mod:`mavtool.detect.occlusion`); 0 disables.
        poi_window: the POI test counts the pixels of bins k - r_k .. k + r_k,
            r_k = floor(poi_window sigma_q(d_k) / bin_size) with the stereo depth error
            sigma_q(d) = d^2 disparity_sigma / (f b) (:mod:`mavtool.detect.range_window`): far
            surfaces spread over several bins by depth noise still pass T_POI; the boxes' bins
            are then taken from their columns' depth modes
            (:func:`mavtool.detect.range_window.mode_depth`). 0.5: r = 1 from ~3.6 m, 2 from
            ~5.1 m with the D435i at 424 px (r = 0, so SPEC §4.2 unchanged, nearer); it
            removes the fragmenting of walkers at 4-5 m. 0 disables (SPEC §4.2 literally).
        column_depths: the near and far edges d_t, d_b of each box come from the centroids of
            its columns' depth histograms instead of whole bins
            (:func:`mavtool.detect.range_window.column_depths`); False: the bin edges of SPEC §4.3.
        centroid_window: half-width of each column's centroid window, in units of the POI
            window radius r_k, plus one bin (3: +-4 bins at r_k = 1, +-1 bin where r_k = 0).
        edge_sigma: how far an obstacle may extend beyond a box edge that is cut by the
            image border or by a nearer obstacle (1 std, m; see
            :func:`mavtool.detect.cubes.inflate_truncated`); 0 disables.
    """

    bin_size: float = 0.05
    max_depth: float = 5.0
    min_depth: float = 0.1
    depth_scale: float = 0.001
    t_h: float = 0.3
    t_w: float = 0.2
    segment_gap: int = 2
    cluster_bin_gap: int = 1
    grow_clusters: bool = True
    seed_span: bool = True
    row_min_fraction: float = 0.1
    row_gap: int = 3
    remove_floor: bool = True
    floor_z: float = 0.0
    floor_margin: float = 0.05
    length_model: str = "spec"
    sigma_p0: float = 0.05
    sigma_s0: float = 0.05
    disparity_sigma_px: float = 0.08
    baseline: float = 0.05
    centre_sigma: float = 0.05
    sigma_mav: float = 0.01
    edge_sigma: float = 1.0
    poi_window: float = 0.5
    occluded_depth_sigma: float = 0.5
    column_depths: bool = True
    centroid_window: float = 3.0

    @property
    def n_bins(self) -> int:
        """Number of depth bins of the U-depth map."""
        return round(self.max_depth / self.bin_size)


@dataclass(frozen=True)
class TrackParams:
    """Constant-velocity Kalman tracker (SPEC §5).

    Attributes:
        accel_psd: white-acceleration process noise spectral density, m^2/s^3. Walking people:
            a walker reversing (Delta v ~ 2.4 m/s) within ~1 s gives q ~ Delta v^2 / T ~ 5;
            on the synthetic pedestrians logs (seeds 0-4) 3-6 give velocity errors within
            0.01 m/s of each other, 8 and more let tracks swap between crossing walkers.
        size_psd: random-walk spectral density of the size, m^2/s (0.02: a walker's size
            is constant; partial views pull a looser size down, and with it the centre).
        init_sigma_v: std of the velocity of a new track (v = 0), m/s.
        gate_prob: chi-square probability of the Mahalanobis gate on (p, s), 6 dof.
        max_coast: delete a track unseen for longer than this, s.
        max_distance: delete a track farther than this from the camera, m.
        min_hits: a track is reported after this many associated detections.
        reacquire: second association stage on position only for tracks that missed
            at least one frame (obstacles reappearing partly visible after occlusion).
        sigma_v_max: bound on the velocity std used for prediction (Eq. 5-18), m/s.
        merge: a detection inside an existing track's footprint, or within the 99 % position
            gate of a track seen in the same frame, does not start a new track (a fragment
            of a partly hidden obstacle), and of two tracks whose centres are within half
            the smaller footprint of each other the younger is deleted.
        report_coast: a confirmed track is reported (to the evaluation and the planner)
            while it was seen within this time, s; older coasting tracks are kept (for
            re-association up to ``max_coast``) but not reported: their constant-velocity
            prediction is no better than the prior once a walker may have turned. A track
            found again after coasting longer than this has its velocity covariance reset.
        imm: estimate (p, v, s) with the two-model IMM of :mod:`mavtool.track.velocity`
            (quiet and manoeuvring CV models) instead of the single CV filter with
            ``accel_psd``; F and H are SPEC §5's in both models. Off by default: on the
            synthetic pedestrians logs (seeds 0-4) it did not lower the velocity error (walker 1
            0.38-0.41 m/s against 0.36-0.38 with the CV filter and the earlier detector; seed 0
            with the current detector 0.25 against 0.22): at 60 Hz one frame's innovation hardly
            tells the models apart, so the manoeuvre model rarely takes over at a turnaround.
        imm_q_low: white-acceleration density of the quiet model, m^2/s^3 (walking straight).
        imm_q_high: density of the manoeuvre model, m^2/s^3 (a walker reversing 2.4 m/s within
            ~0.4 s: q ~ Delta v^2 / T ~ 15).
        imm_straight_s: mean time in the quiet model, s (straight stretches of a few s).
        imm_turn_s: mean time in the manoeuvre model, s (a turn takes ~0.5 s).
    """

    accel_psd: float = 5.0
    size_psd: float = 0.02
    init_sigma_v: float = 1.5
    gate_prob: float = 0.999
    max_coast: float = 1.0
    max_distance: float = 6.0
    min_hits: int = 3
    reacquire: bool = True
    sigma_v_max: float = 0.5
    report_coast: float = 0.3
    merge: bool = True
    imm: bool = False
    imm_q_low: float = 0.5
    imm_q_high: float = 15.0
    imm_straight_s: float = 2.0
    imm_turn_s: float = 0.5


@dataclass(frozen=True)
class ObstacleParams:
    """All parameters of ``mavtool detect``: detection and tracking."""

    detect: DetectParams = field(default_factory=DetectParams)
    track: TrackParams = field(default_factory=TrackParams)

    @classmethod
    def from_dict(cls, data: dict[str, Any], source: str | None = None) -> ObstacleParams:
        """Build from ``{"detect": {...}, "track": {...}}``; unknown keys are errors."""
        if not isinstance(data, dict):
            raise BadInput(source, "parameters must be a mapping with 'detect' and/or 'track'")
        unknown = set(data) - {"detect", "track"}
        if unknown:
            raise BadInput(source, f"unknown parameter section(s): {', '.join(sorted(unknown))}")
        det = _build(DetectParams, data.get("detect") or {}, source, "detect")
        trk = _build(TrackParams, data.get("track") or {}, source, "track")
        return cls(det, trk)

    @classmethod
    def from_yaml(cls, path: str | PathLike[str]) -> ObstacleParams:
        """Load from a YAML file (missing keys keep their defaults)."""
        return cls.from_dict(load_yaml(path) or {}, str(path))

    def with_overrides(self, items: list[str] | tuple[str, ...]) -> ObstacleParams:
        """Apply ``section.name=value`` overrides (values parsed as YAML scalars)."""
        det = dataclasses.asdict(self.detect)
        trk = dataclasses.asdict(self.track)
        for item in items:
            key, sep, raw = item.partition("=")
            section, dot, name = key.strip().partition(".")
            if not sep or not dot or section not in ("detect", "track"):
                raise BadInput(None, f"override {item!r} is not section.name=value (section detect or track)")
            (det if section == "detect" else trk)[name.strip()] = yaml.safe_load(raw)
        return ObstacleParams.from_dict({"detect": det, "track": trk}, "--set")

    def to_dict(self) -> dict[str, Any]:
        return {"detect": dataclasses.asdict(self.detect), "track": dataclasses.asdict(self.track)}


#: allowed values of the string parameters
CHOICES: dict[str, tuple[str, ...]] = {"length_model": ("spec", "width")}


def _build(kind: type[Any], values: dict[str, Any], source: str | None, section: str) -> Any:
    if not isinstance(values, dict):
        raise BadInput(source, f"section {section!r} must be a mapping")
    known = {f.name: f for f in fields(kind)}
    out: dict[str, Any] = {}
    for name, value in values.items():
        if name not in known:
            raise BadInput(source, f"unknown parameter {section}.{name}")
        default = getattr(kind(), name)
        try:
            if isinstance(default, str):
                if not isinstance(value, str) or (name in CHOICES and value not in CHOICES[name]):
                    raise TypeError
                out[name] = value
            elif isinstance(default, bool):
                if not isinstance(value, bool):
                    raise TypeError
                out[name] = value
            elif isinstance(default, int):
                if isinstance(value, bool) or int(value) != value:
                    raise TypeError
                out[name] = int(value)
            else:
                out[name] = float(value)
        except (TypeError, ValueError):
            allowed = f" (one of {', '.join(CHOICES[name])})" if name in CHOICES else ""
            raise BadInput(source, f"parameter {section}.{name} = {value!r} has the wrong type{allowed}") from None
    return kind(**out)
