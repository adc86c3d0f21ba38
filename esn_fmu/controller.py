"""The controller's fixed parts and learned state, built per seed (section 3.1).

Fixed parts (drawn once per seed, never trained): the reservoir ``W_r``
(``U(-0.5, 0.5)`` rescaled to the configured spectral radius) and the input
layer ``W_in`` (``U(-1, 1)`` times the input scaling), shared by ESN-C and
ESN-L.  Learned state: the readout ``w_out`` and the RLS matrix ``P``
(:attr:`ControllerState.w_out`, :attr:`ControllerState.P`), updated in place by
the compiled step.

The paper initialises both reservoir states by 100 steps of zero input.  From
a zero state that is a no-op (``tanh 0 = 0``), so we start the washout from a
state drawn ``U(-1, 1)`` from the reservoir stream; with leak 0.8 and spectral
radius 0.8 the state has shrunk by about ``0.84**100 ≈ 3e-8`` afterwards.  ESN-C
and ESN-L start from the same washed-out state.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .config import ControllerConfig
from .hyper import HYPER_NAMES, draw_hyper
from .kernel import STATE_FIELDS, washout
from .randomness import stream

__all__ = ["ControllerState", "HyperDraws", "init_controller"]



@dataclass(frozen=True, slots=True)
class HyperDraws:
    """Per-seed hyperparameter values, each of shape ``(n_seeds,)``."""

    alpha: np.ndarray
    forgetting_factor: np.ndarray
    k_p: np.ndarray
    k_d: np.ndarray


@dataclass(slots=True)
class ControllerState:
    """Every per-seed array the compiled step reads or writes, batch axis first.

    ``W_rT``: (n, r, r), ``W_inT``: (n, delta, r), ``x_c``/``x_l``/``w_out``: (n, r),
    ``P``: (n, r, r), ``y_window``/``u_window``: (n, delta) holding
    ``[ỹ_{k-delta} .. ỹ_{k-1}]`` and ``[ū_{k-delta} .. ū_{k-1}]`` before step ``k``,
    ``u_f_prev``: (n,), per-seed ``forgetting_factor``, ``k_p``, ``k_d``: (n,),
    scratch space (n, r) (three float64, one int64), and ``diverged_at`` (n,), -1 while finite.
    """

    W_rT: np.ndarray
    W_inT: np.ndarray
    x_c: np.ndarray
    x_l: np.ndarray
    w_out: np.ndarray
    P: np.ndarray
    y_window: np.ndarray
    u_window: np.ndarray
    u_f_prev: np.ndarray
    forgetting_factor: np.ndarray
    k_p: np.ndarray
    k_d: np.ndarray
    scratch_h: np.ndarray
    scratch_px: np.ndarray
    scratch_em1: np.ndarray
    scratch_bits: np.ndarray
    diverged_at: np.ndarray
    x_washed: np.ndarray

    def args(self) -> tuple[np.ndarray, ...]:
        """The arrays in the kernels' argument order (:data:`esn_fmu.kernel.STATE_FIELDS`)."""
        return tuple(getattr(self, name) for name in STATE_FIELDS)

    @property
    def n_seeds(self) -> int:
        return self.x_c.shape[0]

    def restart_loop(self) -> None:
        """Back to the washed-out reservoirs and empty signal histories; keep ``w_out`` and ``P``.

        Used between TESN's prior phase and its closed loop.
        """
        self.x_c[:] = self.x_washed
        self.x_l[:] = self.x_washed
        self.y_window[:] = 0.0
        self.u_window[:] = 0.0
        self.u_f_prev[:] = 0.0


def draw_hyperparameters(config: ControllerConfig, seeds: np.ndarray) -> HyperDraws:
    """Each seed's ``alpha, lambda, K_P, K_D`` (one uniform draw each from its hyper stream)."""
    q = np.stack([stream(s, "hyper").random(len(HYPER_NAMES)) for s in seeds])
    return HyperDraws(**{name: draw_hyper(getattr(config, name), q[:, j]) for j, name in enumerate(HYPER_NAMES)})


def draw_reservoir(config: ControllerConfig, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(W_r, W_in, x_0)`` of one seed: the reservoir, the input layer and the pre-washout state."""
    r, delta = config.reservoir_size, config.tap_size
    rng = stream(seed, "reservoir")
    W_r = rng.uniform(-0.5, 0.5, size=(r, r))
    radius = np.max(np.abs(np.linalg.eigvals(W_r)))
    W_r = W_r * (config.spectral_radius / radius)
    W_in = rng.uniform(-1.0, 1.0, size=(r, delta)) * config.input_scaling
    x0 = rng.uniform(-1.0, 1.0, size=r)
    return W_r, W_in, x0


def init_controller(config: ControllerConfig, seeds: np.ndarray) -> tuple[ControllerState, HyperDraws]:
    """Draw every seed's ESN, readout and hyperparameters; run the washout; ``P_0 = I / alpha``."""
    n, r, delta = len(seeds), config.reservoir_size, config.tap_size
    W_rT = np.empty((n, r, r))
    W_inT = np.empty((n, delta, r))
    x0 = np.empty((n, r))
    w_out = np.empty((n, r))
    for idx, seed in enumerate(seeds):
        W_r, W_in, x0[idx] = draw_reservoir(config, int(seed))
        W_rT[idx] = W_r.T
        W_inT[idx] = W_in.T
        w_out[idx] = stream(int(seed), "readout").standard_normal(r) * config.readout_init_scale
    hyper = draw_hyperparameters(config, seeds)
    scratch_h, scratch_em1, scratch_bits = np.zeros((n, r)), np.zeros((n, r)), np.zeros((n, r), dtype=np.int64)
    washout(x0, W_rT, W_inT, config.leak_rate, config.washout_steps, scratch_h, scratch_em1, scratch_bits)
    P = np.zeros((n, r, r))
    P[:, np.arange(r), np.arange(r)] = (1.0 / hyper.alpha)[:, None]
    state = ControllerState(
        W_rT=W_rT,
        W_inT=W_inT,
        x_c=x0.copy(),
        x_l=x0.copy(),
        w_out=w_out,
        P=P,
        y_window=np.zeros((n, delta)),
        u_window=np.zeros((n, delta)),
        u_f_prev=np.zeros(n),
        forgetting_factor=hyper.forgetting_factor.copy(),
        k_p=hyper.k_p.copy(),
        k_d=hyper.k_d.copy(),
        scratch_h=scratch_h,
        scratch_px=np.zeros((n, r)),
        scratch_em1=scratch_em1,
        scratch_bits=scratch_bits,
        diverged_at=np.full(n, -1, dtype=np.int64),
        x_washed=x0,
    )
    return state, hyper
