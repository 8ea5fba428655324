"""``telemetry.replay`` and ``telemetry.fit`` are modules and, called, the front door's functions.

``telemetry.replay`` is the replay package and ``telemetry.fit`` the fitting module, and
code imports from them by those paths (``from telemetry.replay import load_log``,
``from telemetry.fit import DEFAULT_FREE``). A user of ``import telemetry`` also calls
``telemetry.replay(...)`` and ``telemetry.fit(...)``. A package attribute cannot be
both a module and a function, so each of the two modules is given this class: calling
the module calls the function of the same name in :mod:`telemetry.api`. Nothing else
about the module changes.

Why not the package exporting the two functions instead: the import system sets a
package's attribute to a submodule whenever it first imports the submodule, so a
``telemetry.fit`` function would become the module at the first ``from telemetry.fit
import ...`` anywhere; and if the package imported the submodules first and bound the
functions after, ``import telemetry.fit as m`` (which reads the package's attribute)
would give the function (``tests/test_python_api.py`` checks both orders in a new
interpreter). Setting a module's ``__class__`` to a subclass of ``types.ModuleType`` is
the language reference's way of customizing a module ("Customizing module attribute
access").
"""

from __future__ import annotations

import sys
import types
from typing import Any


class CallableModule(types.ModuleType):
    """A module that, called, runs :mod:`telemetry.api`'s function of its last name."""

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        from telemetry import api

        return getattr(api, self.__name__.rpartition(".")[2])(*args, **kwargs)


def make_callable(module_name: str) -> None:
    """Give the (imported) module ``module_name`` the class :class:`CallableModule`."""
    sys.modules[module_name].__class__ = CallableModule
