"""Every operator a program may call: the built-ins of :mod:`skyquery.engine.ops` and the
plug-ins of the ``skyquery.operators`` entry-point group, by DSL name.

The planner, the executor and the generated reference (:mod:`skyquery.engine.docs`) read
the operators from here. Importing :mod:`skyquery.engine.ops` registers the built-ins;
:mod:`skyquery.engine.registry` itself only declares, so that the operator modules, which
import it, are not imported by it.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import skyquery.engine.ops  # noqa: F401  (registers the built-in operators on import)
from skyquery.engine.registry import REGISTRY, Operator, load_plugins


def operators() -> Mapping[str, type[Operator[Any]]]:
    """Every registered operator (built-ins and plug-ins), by name."""
    load_plugins()
    return REGISTRY


def get_operator(name: str) -> type[Operator[Any]] | None:
    """The operator registered as ``name`` (exact spelling), or None."""
    return operators().get(name)
