"""The controller's fixed parts and learned state, built per seed (section 3.1).

Fixed parts (drawn once per seed, never trained; :class:`~esn_fmu.state.Fixed`): the
reservoir ``W_r`` (``U(-0.5, 0.5)`` rescaled to the configured spectral radius) and the
input layer ``W_in`` (``U(-1, 1)`` times the input scaling), shared by ESN-C and ESN-L,
and the drawn hyperparameters.  Learned state (:class:`~esn_fmu.state.Learned`): the
readout ``w_out`` and the RLS matrix ``P``, updated in place by the compiled step.

The paper initialises both reservoir states by 100 steps of zero input.  From
a zero state that is a no-op (``tanh 0 = 0``), so we start the washout from a
state drawn ``U(-1, 1)`` from the reservoir stream; with leak 0.8 and spectral
radius 0.8 the state has shrunk by about ``0.84**100 ≈ 3e-8`` afterwards.  ESN-C
and ESN-L start from the same washed-out state.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np

from .config import ControllerConfig
from .hyper import HYPER_NAMES, draw_hyper
from .kernel import over_seeds, washout
from .randomness import stream
from .protocol import F_SAT
from .state import ControllerState, Fixed, Histories, Learned, Scratch, seeds_of

__all__ = ["ControllerState", "HyperDraws", "init_controller"]


@dataclass(frozen=True, slots=True)
class HyperDraws:
    """Per-seed hyperparameter values, each of shape ``(n_seeds,)``; the fields are
    :data:`~esn_fmu.hyper.HYPER_NAMES`, in their order (a test checks it)."""

    alpha: np.ndarray
    forgetting_factor: np.ndarray
    k_p: np.ndarray
    k_d: np.ndarray


def draw_hyperparameters(config: ControllerConfig, seeds: np.ndarray) -> HyperDraws:
    """Each seed's ``alpha, lambda, K_P, K_D`` (one uniform draw each from its hyper stream)."""
    q = np.stack([stream(s, "hyper").random(len(HYPER_NAMES)) for s in seeds])
    return HyperDraws(
        **{name: draw_hyper(getattr(config, name), q[:, j]) for j, name in enumerate(HYPER_NAMES)}
    )


@lru_cache(maxsize=1 << 16)
def _unscaled_radius(seed: int, r: int) -> float:
    """The spectral radius of seed ``seed``'s unscaled ``r x r`` reservoir draw.

    The draw is a function of ``(seed, r)`` alone, and the eigenvalues are most of a seed's
    initialisation (docs/performance.md), so runs of one process that share seeds (the
    reproduction's 20 runs) compute each once.
    """
    W_r = stream(seed, "reservoir").uniform(-0.5, 0.5, size=(r, r))
    return float(np.max(np.abs(np.linalg.eigvals(W_r))))


def draw_reservoir(
    config: ControllerConfig, seed: int, p: int = 1
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(W_r, W_in, x_0)`` of one seed: the reservoir, the input layer (a window of ``delta``
    taps per output, ``(r, p delta)``) and the pre-washout state."""
    r, delta = config.reservoir_size, config.tap_size
    rng = stream(seed, "reservoir")
    W_r = rng.uniform(-0.5, 0.5, size=(r, r))
    W_r = W_r * (config.spectral_radius / _unscaled_radius(seed, r))
    W_in = rng.uniform(-1.0, 1.0, size=(r, p * delta)) * config.input_scaling
    x0 = rng.uniform(-1.0, 1.0, size=r)
    return W_r, W_in, x0


def init_controller(
    config: ControllerConfig,
    seeds: np.ndarray,
    *,
    actuator: tuple[Any, Any] = F_SAT,
    u_rest: Any = 0.0,
    gains: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[ControllerState, HyperDraws]:
    """Draw every seed's ESN, readout and hyperparameters; run the washout; ``P_0 = I / alpha``.

    ``actuator`` is the range ``ū`` is clipped to (the plant's,
    :meth:`esn_fmu.protocol.Plant.actuator_range`: a number or one per input); ``u_rest`` is where
    ``ū``'s history starts (the plant's rest input, :class:`esn_fmu.scaling.Scaling`; a number or
    one per input); ``gains`` are the P-D law's ``(G_P, G_D)``, each ``(m, p)``, a pairing of
    inputs with outputs or gain matrices (:meth:`esn_fmu.signals.SignalLayout.feedback_gains`;
    ``None``: one input and one output, ``G = 1``; :class:`esn_fmu.state.Fixed`).
    """
    G_p, G_d = (
        (np.ones((1, 1)),) * 2
        if gains is None
        else (np.asarray(g, dtype=np.float64) for g in gains)
    )
    m, p = G_p.shape
    n, r, delta = len(seeds), config.reservoir_size, config.tap_size
    W_rT = np.empty((n, r, r))
    W_inT = np.empty((n, p * delta, r))
    x0 = np.empty((n, r))
    w_out = np.empty((n, m, r))
    for idx, seed in enumerate(seeds):
        W_r, W_in, x0[idx] = draw_reservoir(config, int(seed), p)
        W_rT[idx] = W_r.T
        W_inT[idx] = W_in.T
        w_out[idx] = (
            stream(int(seed), "readout").standard_normal((m, r)) * config.readout_init_scale
        )
    hyper = draw_hyperparameters(config, seeds)
    low, high = (np.broadcast_to(np.asarray(a, dtype=np.float64), (m,)) for a in actuator)
    rest = np.broadcast_to(np.asarray(u_rest, dtype=np.float64), (m,)).copy()
    fixed = Fixed(
        W_rT,
        W_inT,
        hyper.forgetting_factor.copy(),
        hyper.k_p.copy(),
        hyper.k_d.copy(),
        np.tile(low, (n, 1)),
        np.tile(high, (n, 1)),
        np.tile(G_p, (n, 1, 1)),
        np.tile(G_d, (n, 1, 1)),
    )
    scratch = Scratch.zeros(n, r, p)
    over_seeds(
        n,
        lambda seeds: washout(
            x0[seeds],
            seeds_of(fixed, seeds),
            config.leak_rate,
            config.washout_steps,
            seeds_of(scratch, seeds),
        ),
    )
    P = np.zeros((n, r, r))
    P[:, np.arange(r), np.arange(r)] = (1.0 / hyper.alpha)[:, None]
    histories = Histories(
        x_c=x0.copy(),
        x_l=x0.copy(),
        y_window=np.zeros((n, p, delta)),
        u_window=np.tile(rest[:, None], (n, 1, delta)),
        u_f_prev=np.tile(rest, (n, 1)),
        diverged_at=np.full(n, -1, dtype=np.int64),
    )
    return ControllerState(
        fixed, Learned.start(w_out, P), histories, scratch, x_washed=x0, u_rest=rest
    ), hyper
