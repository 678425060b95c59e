"""The Python API's own entry points beside :mod:`granlmp.runs` and :func:`granlmp.workflows.validate.validate`."""

from __future__ import annotations

from granlmp.scene import Scene
from granlmp.scene import load_scene as _load_scene


def load_scene(scene, overrides: dict | None = None, **keys) -> Scene:
    """A scene file, or a bundled scene by name (``"demo"``, ``"fig4"``, ``"fig2/r0.990"``),
    validated with its overrides: dotted keys in ``overrides`` (``{"system.restitution": 0.95}``)
    or keywords ``table__key`` (``system__restitution=0.95``).

    >>> import granlmp
    >>> granlmp.load_scene("demo", run__sampling_time=200.0).run.sampling_time
    200.0
    """
    merged = dict(overrides or {})
    merged.update({k.replace("__", ".", 1): v for k, v in keys.items()})
    return _load_scene(scene, merged or None)
