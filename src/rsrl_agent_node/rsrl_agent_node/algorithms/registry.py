"""The algorithm registry: a new algorithm is one file in this package.

A module of rsrl_agent_node/algorithms/ that defines a BatchedAgents subclass decorated with
@register("name") is found when the package is imported (discover() imports every module of the
package), and from then on the name works everywhere an algorithm is named: make_agents, the
agent node's `algorithm` parameter, `rsrl sweep --algorithm` (with a group for it in the preset or
--config) and the Ray sweep. docs/adding_an_algorithm.md walks through an example.
`rsrl_agent_node.algorithm_names` lists the registered names without importing torch (for
command lines that must start fast); a test keeps the two equal.
"""
from __future__ import annotations

import importlib
import pkgutil
from typing import Dict, List, Tuple, Type

_CLASSES: Dict[str, type] = {}     # name -> class, in registration order
_ALIASES: Dict[str, str] = {}      # every accepted spelling (lower case) -> name


def register(name: str, aliases: Tuple[str, ...] = ()):
    """Class decorator: make `name` (and its aliases) an algorithm of make_agents."""
    def add(cls: Type) -> Type:
        if name in _CLASSES and _CLASSES[name] is not cls:
            raise ValueError(f"algorithm {name!r} is registered twice ({_CLASSES[name].__name__}, {cls.__name__})")
        cls.algorithm = name
        _CLASSES[name] = cls
        for spelling in (name, *aliases):
            _ALIASES[spelling.lower()] = name
        return cls
    return add


def names() -> Tuple[str, ...]:
    return tuple(_CLASSES)


def canonical_algorithm(name: str) -> str:
    key = str(name).strip().lower()
    if key not in _ALIASES:
        raise ValueError(f"unknown algorithm {name!r}; choose one of {names()}")
    return _ALIASES[key]


def algorithm_class(name: str) -> Type:
    return _CLASSES[canonical_algorithm(name)]


def discover() -> List[str]:
    """Import every module of this package (agents.py first), so their @register calls run."""
    from . import agents  # noqa: F401  (the built-in algorithms register first, in their order)
    package = __name__.rsplit(".", 1)[0]
    found = []
    for info in sorted(pkgutil.iter_modules(importlib.import_module(package).__path__), key=lambda m: m.name):
        if not info.name.startswith("_"):
            importlib.import_module(f"{package}.{info.name}")
            found.append(info.name)
    return found
