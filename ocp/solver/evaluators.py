"""What the Ipopt instances of a lap OCP evaluate: the NLP, its derivatives and nlpsol's options.

:class:`~winglap.ocp.solver.lap.LapOCP` builds one :class:`Evaluators` in its constructor, through
its overridable ``make_evaluators``, before any solver exists; every Ipopt instance of the OCP
(the cold solver, the restart budget, the warm solvers, the race) and the design gradient take
what they evaluate from it.  :class:`~winglap.ocp.solver.compiled.CompiledLapOCP` overrides the
method to hand in a compiled library's functions instead of CasADi's virtual machine.
"""
from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class Evaluators:
    """The NLP and its derivatives as the OCP's solvers and its gradient evaluate them.

    ``nlp``: what ``nlpsol`` solves: the expressions ``{"x", "p", "f", "g"}`` or an oracle
    Function ``(x, p) -> (f, g)``.  ``derivatives``: the hand-built derivative set evaluated in
    one thread (``grad_f``, ``jac_g``, ``hess_lag``, which are nlpsol's options, and the
    gradient's ``_dp``, ``_dpp``); empty where nlpsol derives the NLP itself.  ``threaded``: the
    set the solves that do not race and the sensitivities evaluate, on ``threads`` threads (the
    same object as ``derivatives`` for one thread).  ``options``: nlpsol's options for the solves
    that do not race; ``options_serial``: for the raced solves (derivatives in one thread).
    ``casadi_derivatives``: the CasADi Functions the derivative set was made from (the C export
    generates these), the same as ``derivatives`` unless a subclass loaded compiled ones.
    """

    nlp: object
    derivatives: dict
    threaded: dict
    options: dict
    options_serial: dict
    threads: int = 1
    casadi_derivatives: dict = field(default_factory=dict)


def nlpsol_derivatives(derivs: dict) -> dict:
    """The ``grad_f``/``jac_g``/``hess_lag`` options of ``nlpsol`` in a derivative set (the
    ``_``-prefixed entries are the gradient's own)."""
    return {k: f for k, f in derivs.items() if not k.startswith("_")}


def hand_built(nlp: dict, build, threads: int, options: dict) -> Evaluators:
    """The evaluators of the NLP expressions ``nlp`` with the hand-built derivatives ``build``
    (``(threads, node_code) -> derivative set``,
    :func:`~winglap.ocp.nlp.derivatives.nlp_derivative_builder`): the raced solves in one thread
    each, the others on ``threads``; the node functions compiled where a compiler works
    (:mod:`winglap.ocp.nlp.node_code`), and the pure CasADi set beside them for the C export."""
    serial = build(1)
    threaded = build(threads) if threads > 1 else serial
    return Evaluators(nlp=nlp, derivatives=serial, threaded=threaded,
                      options=dict(options, **nlpsol_derivatives(threaded)),
                      options_serial=dict(options, **nlpsol_derivatives(serial)),
                      threads=threads, casadi_derivatives=build(1, "vm"))


def casadi_derived(nlp: dict, options: dict) -> Evaluators:
    """The evaluators of the NLP expressions ``nlp`` with nlpsol's own derivatives."""
    return Evaluators(nlp=nlp, derivatives={}, threaded={}, options=options, options_serial=options)
