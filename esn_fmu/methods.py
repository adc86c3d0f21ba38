"""The control methods, declared once: what each is made of and which control law closes its loop.

A method is data (:class:`MethodSpec`): whether it has the ESN feedforward ``u^f``, the
P-D feedback ``u^b``, a prior open-loop training phase, whether its readout learns online,
and its control law (:class:`Law`).  Everything else derives from this table: the
command line's ``--method`` choices and help, the compiled kernel's law selection
(:mod:`esn_fmu.kernel`), the prior phase (:mod:`esn_fmu.simulation`), the pre-flight
estimate, the figures' labels and ``esn-fmu scenarios``.

Adding a method is one :class:`Method` member and one :data:`METHODS` entry here; a new
control law is one :class:`Law` here and its branch in
:func:`esn_fmu.equations.control_law` (``docs/architecture.md``).

This module imports nothing but the standard library (an import-linter contract keeps it so).

Examples
--------
>>> Method.parse("TESN+FB").spec.prior_phase, Method.TESN_FB.spec.law.name
(True, 'esn+fb')
>>> [m.value for m in Method if m.spec.in_paper]
['esn+fb', 'esn', 'tesn', 'fb']
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

__all__ = [
    "Law",
    "LAWS",
    "LAW_ESN_FB",
    "LAW_FEEDFORWARD",
    "LAW_FEEDBACK",
    "LAW_OPEN_LOOP",
    "Method",
    "MethodSpec",
    "METHODS",
    "method_help",
]


class MethodError(ValueError):
    """An unknown method name (the config layer turns it into its ``ConfigError``)."""


@dataclass(frozen=True, slots=True)
class Law:
    """A control law: how ``u_k`` is formed, and which parts of the controller it needs.

    ``code`` is what the compiled kernel receives (an index into :data:`LAWS`).
    """

    code: int
    name: str
    equation: str
    feedforward: bool
    """It uses the ESN-C readout ``u^f_k = w_k x^C_k``."""
    feedback: bool
    """It uses the P-D law ``u^b_k``."""
    learns: bool
    """The RLS trains the readout on the ESN-L at every step (and the reservoirs are driven)."""

    @property
    def open_loop(self) -> bool:
        """Neither feedforward nor feedback: ``u_k`` is a given input (a prior phase)."""
        return not (self.feedforward or self.feedback)


LAW_ESN_FB = Law(
    0,
    "esn+fb",
    "u_k = ū_{k-1} + u^f_k - u^f_{k-1} + u^b_k",
    feedforward=True,
    feedback=True,
    learns=True,
)
"""Eq. (ESN+FB output)."""
LAW_FEEDFORWARD = Law(
    1, "feedforward", "u_k = u^f_k", feedforward=True, feedback=False, learns=True
)
"""Eq. (TESN output): ESN and TESN."""
LAW_FEEDBACK = Law(
    2, "feedback", "u_k = ū_{k-1} + u^b_k", feedforward=False, feedback=True, learns=False
)
"""Eq. (FB output)."""
LAW_OPEN_LOOP = Law(
    3, "open loop", "u_k = a given input", feedforward=False, feedback=False, learns=True
)
"""A prior phase's open-loop training (TESN): the input is given, the RLS learns on the ESN-L."""

LAWS: tuple[Law, ...] = (LAW_ESN_FB, LAW_FEEDFORWARD, LAW_FEEDBACK, LAW_OPEN_LOOP)
"""Every law, indexed by its code."""


class Method(str, enum.Enum):
    """The control methods: the paper's four, and the ones built from the same parts beyond it.

    Each member's :attr:`spec` says what it is (:data:`METHODS`).
    """

    ESN_FB = "esn+fb"
    ESN = "esn"
    TESN = "tesn"
    FB = "fb"
    TESN_FB = "tesn+fb"

    @property
    def spec(self) -> "MethodSpec":
        """What this method is made of."""
        return METHODS[self]

    @classmethod
    def parse(cls, value: "str | Method") -> "Method":
        """A method from its name or an alias, in any case (``"ESN+FB"``, ``"esnfb"``,
        ``"esn_fb"``)."""
        if isinstance(value, Method):
            return value
        text = str(value).strip().lower()
        for method, spec in METHODS.items():
            if text == method.value or text in spec.aliases:
                return method
        raise MethodError(
            f"unknown method {value!r}: choose one of {', '.join(m.value for m in cls)}"
        )


@dataclass(frozen=True, slots=True)
class MethodSpec:
    """One control method: its label, aliases, parts and law."""

    label: str
    """As the figures and reports write it (``ESN+FB``)."""
    law: Law
    """The control law of its closed loop."""
    prior_phase: bool
    """It is trained open loop on prior data ``f_sat(N(mean, std))`` before the closed loop
    (TESN's)."""
    summary: str
    """One line for ``--help``."""
    aliases: tuple[str, ...] = ()
    in_paper: bool = True
    """One of the paper's four methods (the others are ours, built from the same parts)."""

    @property
    def feedforward(self) -> bool:
        """It has the ESN feedforward ``u^f``."""
        return self.law.feedforward

    @property
    def feedback(self) -> bool:
        """It has the P-D feedback ``u^b``."""
        return self.law.feedback

    @property
    def learns(self) -> bool:
        """Its readout is trained online by the RLS."""
        return self.law.learns


METHODS: dict[Method, MethodSpec] = {
    Method.ESN_FB: MethodSpec(
        "ESN+FB",
        LAW_ESN_FB,
        prior_phase=False,
        aliases=("esnfb", "esn_fb", "esn-fb"),
        summary="online ESN feedforward plus the P-D feedback (the paper's method)",
    ),
    Method.ESN: MethodSpec("ESN", LAW_FEEDFORWARD, prior_phase=False, summary="online ESN alone"),
    Method.TESN: MethodSpec(
        "TESN",
        LAW_FEEDFORWARD,
        prior_phase=True,
        summary="ESN pre-trained on prior open-loop data, then online alone",
    ),
    Method.FB: MethodSpec("FB", LAW_FEEDBACK, prior_phase=False, summary="the P-D feedback alone"),
    Method.TESN_FB: MethodSpec(
        "TESN+FB",
        LAW_ESN_FB,
        prior_phase=True,
        in_paper=False,
        aliases=("tesnfb", "tesn_fb", "tesn-fb"),
        summary="pre-trained ESN plus the P-D feedback (beyond the paper)",
    ),
}
"""Every method's spec (a test checks each :class:`Method` member has one)."""


def method_help() -> str:
    """The ``--method`` help text: every method with its summary."""
    return "; ".join(f"{m.value}: {spec.summary}" for m, spec in METHODS.items())


if set(METHODS) != set(Method):  # pragma: no cover - a declaration error, caught at import
    raise ImportError(
        f"esn_fmu.methods: methods without a spec: {sorted(set(Method) - set(METHODS))}"
    )
