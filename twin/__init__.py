"""PyBullet digital twin of the Neves & Angélico reaction-wheel unicycle.

The names a user starts from (``docs/python-api.md``)::

    import twin

    run = twin.simulate()          # the paper's scenario (φ0 = −5°, ψ0 = +5°, 10 s)
    print(run.summary())           # what `twin simulate --json` prints
    run.plot("run.png")

=======================================  ================================================
name                                     what
=======================================  ================================================
``Params``, ``load_params(path)``        the parameters (Table I) and a TOML override
``Scenario``, ``load_scenario(path)``    initial condition and impulses
``simulate(...)``                        a closed-loop run -> :class:`SimulationResult`
``paper_model()``, ``derived_model()``,  the paper's (eqs. 20–22), the derived and the
``closed_form_model()``                  closed-form linear models (:class:`LinearModel`)
``design_lqr(model, params)``            ZOH, Bryson weights, DLQR -> :class:`LqrDesign`
``dlqr``, ``bryson_weights``             the design steps (``twin.controllers``)
``make_controller(name, params)``        ``"lqr"``, ``"pid"``, ``"survey-lqr"``
=======================================  ================================================

The names load on first use (PEP 562): ``import twin`` imports neither PyBullet nor
python-control nor matplotlib.
"""

from __future__ import annotations

import importlib
from typing import Any

__version__ = "0.1.0"

_EXPORTS = {
    "Params": "twin.params",
    "ParameterError": "twin.params",
    "load_params": "twin.params",
    "Scenario": "twin.scenario",
    "load_scenario": "twin.scenario",
    "simulate": "twin.api",
    "SimulationResult": "twin.api",
    "LinearModel": "twin.model",
    "DiscreteModel": "twin.controllers",
    "paper_model": "twin.model",
    "derived_model": "twin.model",
    "closed_form_model": "twin.model",
    "LqrDesign": "twin.controllers",
    "design_lqr": "twin.controllers",
    "dlqr": "twin.controllers",
    "bryson_weights": "twin.controllers",
    "make_controller": "twin.controllers",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name not in _EXPORTS:
        raise AttributeError(f"module 'twin' has no attribute {name!r}")
    return getattr(importlib.import_module(_EXPORTS[name]), name)


def __dir__() -> list[str]:
    return sorted([*_EXPORTS, "__version__"])
