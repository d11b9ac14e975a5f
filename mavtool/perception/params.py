"""Parameters of obstacle perception: detection and tracking together, with their defaults.

``ObstacleParams`` is the one parameter object of ``mavtool detect``; it nests the
detection (:class:`~mavtool.detect.params.DetectParams`) and the tracking
(:class:`~mavtool.track.params.TrackParams`) parameters and loads from YAML::

    detect: {t_h: 0.3, t_w: 0.2}
    track: {gate_prob: 0.999}

and from ``key=value`` overrides such as ``detect.t_h=0.4``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from os import PathLike
from typing import Any

from mavtool.detect.params import DetectParams
from mavtool.params import Params, params_from_document, params_from_mapping, params_from_yaml
from mavtool.params import with_overrides as apply_overrides
from mavtool.track.params import TrackParams


@dataclass(frozen=True)
class ObstacleParams(Params):
    """All parameters of ``mavtool detect``: detection and tracking, from YAML::

        detect: {t_h: 0.3, t_w: 0.2}
        track: {gate_prob: 0.999}

    (missing keys keep their defaults, unknown keys and bad values are
    :class:`~mavtool.errors.ParamError` naming the dotted key, ``detect.t_h``) and from
    ``section.name=value`` overrides (``detect.t_h=0.4``).
    """

    detect: DetectParams = field(default_factory=DetectParams)
    track: TrackParams = field(default_factory=TrackParams)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any] | None, source: str | None = None) -> ObstacleParams:
        """Build from ``{"detect": {...}, "track": {...}}``; ParamError for unknown keys or bad values."""
        if source is None:
            return params_from_mapping(cls, data)
        return params_from_document(cls, data, source)

    @classmethod
    def from_yaml(cls, path: str | PathLike[str]) -> ObstacleParams:
        """Load from a YAML file (missing keys keep their defaults); BadInput when it cannot be read."""
        return params_from_yaml(cls, path)

    def with_overrides(self, items: Iterable[str], source: str = "--set") -> ObstacleParams:
        """Apply ``section.name=value`` overrides (values parsed as YAML scalars)."""
        return apply_overrides(self, items, source)

    def to_dict(self) -> dict[str, Any]:
        return {"detect": dataclasses.asdict(self.detect), "track": dataclasses.asdict(self.track)}
