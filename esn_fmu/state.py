"""The controller's per-seed state, grouped by what it is (batch axis first in every array).

Four groups travel together through the compiled kernels (:mod:`esn_fmu.kernel`), each a
named tuple of arrays so the kernels take a few named groups, not a long row of arrays:

* :class:`Fixed`: drawn once per seed and never trained: the reservoir ``W_r`` and the
  input layer ``W_in`` (both transposed, see :mod:`esn_fmu.equations`), and the drawn
  hyperparameters the step uses (``lambda``, ``K_P``, ``K_D``);
* :class:`Learned`: what the RLS learns: the readout ``w_out`` and the inverse-correlation
  estimate ``P`` (stored with a running scale and its latest rank-one update pending, see
  :func:`esn_fmu.equations.rls_update`; :meth:`Learned.rls_matrix` gives the matrix itself);
* :class:`Histories`: what the loop carries from one step to the next: both reservoir
  states, the windows of past measurements and applied inputs, the previous feedforward
  output, and the step at which the seed diverged (``-1`` while finite);
* :class:`Scratch`: working space of the step, never read before it is written.

Inside the kernels the same classes hold one seed's views (``Fixed.W_rT`` is then
``(r, r)`` and ``Fixed.k_p`` a float), built by ``esn_fmu.kernel._fixed_of`` and its siblings.

Every array has the plant's dimensions: ``m`` inputs and ``p`` outputs (the signal layout,
:mod:`esn_fmu.signals`); the ESN's input is a window of ``delta`` samples per output and its
readout has a row per input.  A saved state (:meth:`ControllerState.arrays`) leaves out an element
axis of width one, so a SISO controller saves exactly the arrays it always has.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .equations import settle_rls
from .errors import ConfigError

__all__ = [
    "Fixed",
    "Learned",
    "Histories",
    "Scratch",
    "ControllerState",
    "seeds_of",
    "check_saved",
]


def seeds_of(group, seeds: slice):
    """``group`` (any of the four) over the seeds ``seeds`` only: the same class, views of its
    arrays."""
    return type(group)(*(a[seeds] for a in group))


class Fixed(NamedTuple):
    """Per seed, never trained: ``W_rT`` (n, r, r), ``W_inT`` (n, p delta, r) (output ``j``'s
    window meets rows ``j delta .. (j + 1) delta - 1``), ``forgetting_factor``, ``k_p``, ``k_d``
    (n,), the actuator's range of each input, ``u_min``, ``u_max`` (n, m), and the P-D law's
    pairing of inputs with outputs, ``G_p``, ``G_d`` (n, m, p): input ``i``'s feedback is
    ``k_p sum_j G_p[i, j] e_j + k_d sum_j G_d[i, j] d_j`` (ones for one input and one output)."""

    W_rT: np.ndarray
    W_inT: np.ndarray
    forgetting_factor: np.ndarray
    k_p: np.ndarray
    k_d: np.ndarray
    u_min: np.ndarray
    u_max: np.ndarray
    G_p: np.ndarray
    G_d: np.ndarray


class Learned(NamedTuple):
    """Trained by the RLS, in place: the readout ``w_out`` (n, m, r) and the RLS matrix (shared by
    the rows), stored as
    ``p_scale (P - q q^T)``: ``P`` (n, r, r), its pending rank-one update ``q`` (n, r) and a running
    scale ``p_scale`` (n,) (see :func:`esn_fmu.equations.rls_update`)."""

    w_out: np.ndarray
    P: np.ndarray
    q: np.ndarray
    p_scale: np.ndarray

    @classmethod
    def start(cls, w_out: np.ndarray, P: np.ndarray) -> "Learned":
        """The initial readout and RLS matrix, with nothing pending."""
        n, r = w_out.shape[0], w_out.shape[-1]
        return cls(w_out, P, np.zeros((n, r)), np.ones(n))

    def rls_matrix(self) -> np.ndarray:
        """Each seed's RLS matrix ``P_{k-1}``, the pending update and the scale folded in (a
        copy, (n, r, r))."""
        P, q, p_scale = self.P.copy(), self.q.copy(), self.p_scale.copy()
        for i in range(P.shape[0]):
            settle_rls(P[i], q[i], p_scale[i : i + 1])
        return P


class Histories(NamedTuple):
    """Carried from step to step: ``x_c``, ``x_l`` (n, r); ``y_window`` (n, p, delta) and
    ``u_window`` (n, m, delta) holding ``[ỹ_{k-delta} .. ỹ_{k-1}]`` of each output and
    ``[ū_{k-delta} .. ū_{k-1}]`` of each input before step ``k``; ``u_f_prev`` (n, m);
    ``diverged_at`` (n,) int64, -1 while the seed is finite."""

    x_c: np.ndarray
    x_l: np.ndarray
    y_window: np.ndarray
    u_window: np.ndarray
    u_f_prev: np.ndarray
    diverged_at: np.ndarray


class Scratch(NamedTuple):
    """Working space: ``h``, ``h2`` (the two reservoirs' pre-activations), ``px`` (``P x``),
    ``em1`` and ``bits`` (int64) for :func:`esn_fmu.equations.tanh_inplace`, each (n, r); the
    outputs' errors ``y^d - ỹ`` and changes ``ỹ_{k-1} - ỹ`` for the P-D law, each (n, p)."""

    h: np.ndarray
    h2: np.ndarray
    px: np.ndarray
    em1: np.ndarray
    bits: np.ndarray
    error: np.ndarray
    change: np.ndarray

    @classmethod
    def zeros(cls, n: int, r: int, p: int = 1) -> "Scratch":
        return cls(
            *(np.zeros((n, r)) for _ in range(4)),
            np.zeros((n, r), dtype=np.int64),
            np.zeros((n, p)),
            np.zeros((n, p)),
        )


@dataclass(slots=True)
class ControllerState:
    """Every seed's controller: the four groups the kernels take, and the washed-out reservoir state
    ``x_washed`` (n, r) the loop restarts from."""

    fixed: Fixed
    learned: Learned
    histories: Histories
    scratch: Scratch
    x_washed: np.ndarray
    u_rest: np.ndarray
    """The normalised inputs the plant rests at (m,): ``ū``'s and ``u^f``'s history before the
    first step (the paper's ``ū_{-1} = u^f_{-1} = 0`` for its plants, so ESN+FB's first input is
    ``u^f_0 + u^b_0`` on any plant)."""

    def groups(self, seeds: slice | None = None) -> tuple[Fixed, Learned, Histories, Scratch]:
        """The groups in the kernels' argument order (with ``seeds``, views of those seeds only)."""
        groups = self.fixed, self.learned, self.histories, self.scratch
        return groups if seeds is None else tuple(seeds_of(g, seeds) for g in groups)  # type: ignore[return-value]

    @property
    def n_seeds(self) -> int:
        return self.x_washed.shape[0]

    @property
    def diverged_at(self) -> np.ndarray:
        """The step each seed diverged at, -1 while finite (shape ``(n_seeds,)``)."""
        return self.histories.diverged_at

    SAVED = {
        "fixed": tuple(f for f in Fixed._fields if f not in ("G_p", "G_d")),
        "learned": Learned._fields,
        "histories": Histories._fields,
    }
    """What a saved controller holds, by group (every field of :class:`Fixed`, :class:`Learned` and
    :class:`Histories` but the pairing, which the config gives; the scratch is working space),
    with ``x_washed`` and ``u_rest``."""
    SAVED_NAMES = (*SAVED["fixed"], *Learned._fields, *Histories._fields, "x_washed", "u_rest")
    """The names of :meth:`arrays`, in its order."""

    @property
    def dimensions(self) -> tuple[int, int]:
        """``(m, p)``: the inputs and the outputs."""
        return self.fixed.G_p.shape[1], self.fixed.G_p.shape[2]

    @staticmethod
    def saved_shapes(r: int, delta: int, m: int = 1, p: int = 1) -> dict[str, tuple[int, ...]]:
        """Each saved array's shape per seed (:meth:`arrays`): an element axis of width one is
        left out, so a SISO controller's arrays are those it has always saved."""

        def axes(*dims: int) -> tuple[int, ...]:
            return tuple(d for d in dims if d != 1)

        return {
            "W_rT": (r, r),
            "W_inT": (p * delta, r),
            "forgetting_factor": (),
            "k_p": (),
            "k_d": (),
            "u_min": axes(m),
            "u_max": axes(m),
            "w_out": (*axes(m), r),
            "P": (r, r),
            "q": (r,),
            "p_scale": (),
            "x_c": (r,),
            "x_l": (r,),
            "y_window": (*axes(p), delta),
            "u_window": (*axes(m), delta),
            "u_f_prev": axes(m),
            "diverged_at": (),
            "x_washed": (r,),
            "u_rest": axes(m),
        }

    @classmethod
    def zeros(cls, n: int, r: int, delta: int, m: int = 1, p: int = 1) -> "ControllerState":
        """``n`` seeds of a controller with reservoir size ``r``, tap size ``delta``, ``m`` inputs
        and ``p`` outputs, every array zero but the pairing (ones)."""
        fixed = Fixed(
            np.zeros((n, r, r)),
            np.zeros((n, p * delta, r)),
            *(np.zeros(n) for _ in range(3)),
            np.zeros((n, m)),
            np.zeros((n, m)),
            np.ones((n, m, p)),
            np.ones((n, m, p)),
        )
        learned = Learned(np.zeros((n, m, r)), np.zeros((n, r, r)), np.zeros((n, r)), np.ones(n))
        histories = Histories(
            np.zeros((n, r)),
            np.zeros((n, r)),
            np.zeros((n, p, delta)),
            np.zeros((n, m, delta)),
            np.zeros((n, m)),
            np.full(n, -1, dtype=np.int64),
        )
        return cls(
            fixed,
            learned,
            histories,
            Scratch.zeros(n, r, p),
            x_washed=np.zeros((n, r)),
            u_rest=np.zeros(m),
        )

    def arrays(self) -> dict[str, np.ndarray]:
        """The controller's state as named arrays, batch axis first (copies, in
        :meth:`saved_shapes`): what :meth:`restore` takes back and what a run saves
        (:func:`esn_fmu.logs.read_controller`)."""
        m, p = self.dimensions
        r, delta = self.x_washed.shape[1], self.histories.y_window.shape[2]
        shapes = self.saved_shapes(r, delta, m, p)
        n = self.n_seeds
        out = {
            name: np.array(getattr(getattr(self, group), name)).reshape(n, *shapes[name])
            for group, names in self.SAVED.items()
            for name in names
        }
        out["x_washed"] = self.x_washed.copy()
        out["u_rest"] = np.tile(self.u_rest, (n, 1)).reshape(n, *shapes["u_rest"])
        return out

    def restore(self, arrays: dict[str, np.ndarray]) -> None:
        """Put a saved state back (``arrays`` as :meth:`arrays` gives them, for these seeds in
        this order), in place, so the compiled step continues exactly where the saved one
        stopped."""
        for group, names in self.SAVED.items():
            target = getattr(self, group)
            for name in names:
                getattr(target, name)[...] = np.asarray(arrays[name]).reshape(
                    getattr(target, name).shape
                )
        self.x_washed[...] = arrays["x_washed"]
        self.u_rest = np.asarray(arrays["u_rest"], dtype=np.float64).reshape(self.n_seeds, -1)[0]

    def restart_loop(self) -> None:
        """Back to the washed-out reservoirs and empty signal histories; keep ``w_out`` and ``P``.

        Used between TESN's prior phase and its closed loop.
        """
        h = self.histories
        h.x_c[:] = self.x_washed
        h.x_l[:] = self.x_washed
        h.y_window[:] = 0.0
        h.u_window[:] = self.u_rest[None, :, None]
        h.u_f_prev[:] = self.u_rest[None, :]


_LEARNED = ("w_out", "P", "q", "x_c", "x_l", "y_window", "u_window", "u_f_prev", "x_washed")
"""What a seed that stayed finite holds finite (a diverged seed's may not be)."""


def check_saved(saved: dict[str, np.ndarray], seeds: list[int], where: str) -> None:
    """Refuse saved controllers (:meth:`ControllerState.arrays`, batch first, of ``seeds``) that
    no run could have saved: a forgetting factor outside (0, 1], a negative or non-finite gain,
    an actuator range that is empty, a non-finite reservoir, RLS scale or (for a seed that stayed
    finite) learned array; a :class:`ConfigError` naming the seed, the value and ``where``
    (the saved run).  What a tampered or damaged file holds is never used in silence."""

    def refuse(i: int, what: str) -> None:
        raise ConfigError(
            f"{where}: seed {seeds[i]}'s saved controller has {what}: no run saves that (the file "
            "was changed or damaged); run the saved run again"
        )

    n = len(seeds)
    flat = {name: np.asarray(values).reshape(n, -1) for name, values in saved.items()}
    for i in range(n):
        lam = float(flat["forgetting_factor"][i, 0])
        if not 0.0 < lam <= 1.0:
            refuse(i, f"forgetting_factor={lam!r} (it must be in (0, 1])")
        for gain in ("k_p", "k_d"):
            value = float(flat[gain][i, 0])
            if not (np.isfinite(value) and value >= 0.0):
                refuse(i, f"{gain}={value!r} (it must be finite and >= 0)")
        u_min, u_max = flat["u_min"][i], flat["u_max"][i]
        if np.isnan(u_min).any() or np.isnan(u_max).any() or (u_min >= u_max).any():
            refuse(i, f"an actuator range u_min={u_min.tolist()}, u_max={u_max.tolist()}")
        for name in ("W_rT", "W_inT"):
            if not np.isfinite(flat[name][i]).all():
                refuse(i, f"a non-finite {name}")
        p_scale = float(flat["p_scale"][i, 0])
        if not (np.isfinite(p_scale) and p_scale > 0.0):
            refuse(i, f"p_scale={p_scale!r} (the RLS matrix's scale must be finite and > 0)")
        diverged = int(flat["diverged_at"][i, 0])
        if diverged < -1:
            refuse(i, f"diverged_at={diverged}")
        if diverged == -1:
            for name in _LEARNED:
                if not np.isfinite(flat[name][i]).all():
                    refuse(i, f"a non-finite {name} though it stayed finite (diverged_at=-1)")
