"""YAML documents: PyYAML's safe loader with YAML 1.2 numbers, and files read into it.

Every YAML file mavtool reads goes through :func:`load_yaml` (parameter files, obstacle sizes,
EuRoC sensor.yaml, Kalibr files); a document that cannot be read, decoded or parsed is
:class:`~mavtool.errors.BadInput` naming the file.
"""

from __future__ import annotations

import os
import re
from typing import Any

from mavtool.errors import BadInput


def yaml_loader() -> type:
    """PyYAML's safe loader that also reads ``1e6`` and ``-2E-3`` as numbers (YAML 1.2; 1.1 wants a dot)."""
    import yaml

    global _LOADER
    if _LOADER is None:

        class Loader(yaml.SafeLoader):
            pass

        Loader.add_implicit_resolver(
            "tag:yaml.org,2002:float",
            re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
            list("-+0123456789"),
        )
        _LOADER = Loader
    return _LOADER


_LOADER: type | None = None


def yaml_scalar(text: str) -> Any:
    """A YAML document read with :func:`yaml_loader` (a ``--set`` value: ``1e6``, ``true``, ``[1, 2]``)."""
    import yaml

    return yaml.load(text, Loader=yaml_loader())


def load_yaml(path: str | os.PathLike[str], what: str = "parameter file") -> Any:
    """The document in the YAML file ``path``; BadInput when it cannot be read, decoded or parsed.

    A first line ``%YAML:1.0`` (OpenCV's FileStorage header, as in EuRoC's sensor.yaml) is skipped:
    PyYAML reads only ``%YAML 1.x`` directives.
    """
    from mavtool.io.textfile import read_text

    text = read_text(path, what)
    if text.startswith("%YAML:"):
        text = text.split("\n", 1)[1] if "\n" in text else ""
    return parse_yaml(text, path)


def parse_yaml(text: str, source: str | os.PathLike[str]) -> Any:
    """The YAML document ``text`` (from ``source``, named in the error); BadInput when it does not parse."""
    import yaml

    try:
        return yaml_scalar(text)
    except yaml.YAMLError as exc:
        raise BadInput(source, f"not valid YAML: {str(exc).splitlines()[0]}") from exc
    except (ValueError, TypeError, OverflowError, IndexError, KeyError, AttributeError) as exc:
        # PyYAML's constructors on a tag whose value does not fit (!!int 1.5, !!int '', !!binary x)
        raise BadInput(source, f"not valid YAML: {' '.join(str(exc).split())[:200]}") from exc
    except RecursionError as exc:
        raise BadInput(source, "not valid YAML: nested too deeply") from exc
