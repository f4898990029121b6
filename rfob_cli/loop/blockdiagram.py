"""State-space model of the whole force loop, assembled block by block.

This is the independent route to the closed-loop poles: it knows nothing of
eq. (7)-(10) or (28).  It writes each block of Figs. 1, 3 and 4 as its own
equations and lets linear algebra close the loop:

* plant: ``M_m x'' = K_F I - F_load`` with ``F_load = D_env x' + K_env x``
  (eq. (6), in contact, ``x_env = 0``);
* velocity measurement: ideal (``v_m = x'``) or the pseudo-derivative
  ``v_m = g_v s / (s + g_v) x``;
* DOB (Fig. 1): ``F_dis_hat = g_D / (s + g_D) (K_Fn I + g_D M_mn v_m)
  - g_D M_mn v_m``;
* RFOB (Fig. 3): ``F_load_hat = g_R / (s + g_R) (K_F_hat I + g_R M_hat v_m)
  - g_R M_hat v_m`` (friction is zero in the linear model);
* force controller (Fig. 4): ``a_des = C_f (F_ref - F_load_hat)``,
  ``I = (M_mn a_des + F_dis_hat) / K_Fn``.

Each signal is a row vector over ``[states..., F_ref]``; the current ``I``
is an explicit function of the states (no algebraic loop), so the model is
``x' = A x + B F_ref``, ``F_load_hat = C x + D F_ref``.
"""

from __future__ import annotations


from typing import TYPE_CHECKING

import numpy as np

from rfob_cli.records import frozen

if TYPE_CHECKING:
    from rfob_cli.loop.model import Loop

__all__ = ["StateSpace", "force_loop", "open_loop_at_plant_input", "designed_loop_poles", "dc_gain"]


@frozen
class _Blocks:
    # the loop's numbers under the short names of the block equations
    mass: float
    thrust: float
    nominal_mass: float
    nominal_thrust: float
    identified_mass: float
    identified_thrust: float
    g_dob: float
    g_rfob: float
    c_f: float
    d_env: float
    k_env: float
    gv: float | None

    @classmethod
    def of(cls, loop: "Loop", ideal_velocity: bool) -> "_Blocks":
        return cls(loop.mass_kg, loop.thrust_n_per_a, loop.nominal_mass_kg, loop.nominal_thrust_n_per_a,
                   loop.identified_mass_kg, loop.identified_thrust_n_per_a, loop.g_dob_rad_s,
                   loop.g_rfob_rad_s, loop.c_f_per_kg, loop.d_env_n_s_per_m, loop.k_env_n_per_m,
                   None if ideal_velocity else loop.g_v_rad_s)


@frozen
class StateSpace:
    """Continuous-time model ``x' = A x + B u``, ``y = C x + D u``.

    ``u`` is ``F_ref`` [N] and ``y`` is ``F_load_hat`` [N].
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    states: tuple[str, ...]

    def poles(self) -> np.ndarray:
        """Eigenvalues of ``A``, sorted by real then imaginary part."""
        eig = np.linalg.eigvals(self.A)
        return eig[np.lexsort((eig.imag, eig.real))]


def open_loop_at_plant_input(loop: "Loop", *, ideal_velocity: bool = False) -> StateSpace:
    """The loop broken at the plant input: ``I_in`` drives the plant, the output is minus the controller's ``I``.

    The observers keep using the commanded current (the firmware's), so
    the result is the loop gain ``L`` of negative feedback: closing it
    (``I_in = I``) gives :func:`force_loop`, whose characteristic polynomial is
    ``det(sI - A) (1 + L)``.  ``F_ref = 0``.
    """
    return force_loop(loop, ideal_velocity=ideal_velocity, _open=True)


def force_loop(loop: "Loop", *, ideal_velocity: bool = False,
               drop_unregulated_position: bool = True, _open: bool = False) -> StateSpace:
    """Assemble the closed force loop of Fig. 4 from its blocks.

    Parameters
    ----------
    loop : rfob_cli.loop.model.Loop
        Plant, observers, controller and environment.
    ideal_velocity : bool, optional
        Ideal velocity ``v_m = x'`` instead of the pseudo-derivative ``g_v``.
    drop_unregulated_position : bool, optional
        With ``k_env == 0`` nothing depends on the position ``x``, whose mode
        sits at ``s = 0`` and is neither regulated nor seen by the force.
        When True (default) that state is left out.

    Returns
    -------
    StateSpace
        States ``x, v, [v_m], q_dob, q_rfob`` where ``v_m`` is the
        filtered velocity (only with a finite ``gv``).
    """
    p = _Blocks.of(loop, ideal_velocity)
    keep_x = not (drop_unregulated_position and p.k_env == 0.0)
    rows, current, f_load_hat, names = _rows(p, keep_x, _open)
    n = len(names)
    if _open:
        return StateSpace(A=rows[:, :n], B=rows[:, n:], C=-current[np.newaxis, :n], D=-current[np.newaxis, n:],
                          states=tuple(names))
    return StateSpace(
        A=rows[:, :n],
        B=rows[:, n:],
        C=f_load_hat[np.newaxis, :n],
        D=f_load_hat[np.newaxis, n:],
        states=tuple(names),
    )


def _rows(p: _Blocks, keep_x: bool, _open: bool = False):
    """The block equations as rows over ``[states..., F_ref]``.

    Every number of ``p`` may be a scalar or an array of shape ``(N, 1)``
    (a batch of loops, :func:`designed_loop_poles`); the rows then have a
    leading batch axis.
    """
    names = ["v", "q_dob", "q_rfob"]
    if keep_x:
        names.insert(0, "x")
    if p.gv is not None:
        names.insert(names.index("v") + 1, "v_m")
    n = len(names)
    idx = {name: i for i, name in enumerate(names)}

    def state(name: str) -> np.ndarray:
        row = np.zeros(n + 1)
        row[idx[name]] = 1.0
        return row

    zero = np.zeros(n + 1)
    ref = np.zeros(n + 1)
    ref[n] = 1.0

    x = state("x") if keep_x else zero
    v = state("v")
    # Velocity measurement: v_m' = g_v (v - v_m), i.e. v_m = g_v s / (s + g_v) x.
    v_m = state("v_m") if p.gv is not None else v
    q_dob = state("q_dob")
    q_rfob = state("q_rfob")

    f_dis_hat = q_dob - p.g_dob * p.nominal_mass * v_m
    f_load_hat = q_rfob - p.g_rfob * p.identified_mass * v_m
    a_des = p.c_f * (ref - f_load_hat)
    current = (p.nominal_mass * a_des + f_dis_hat) / p.nominal_thrust
    f_load = p.d_env * v + p.k_env * x

    if _open:  # the plant's current is an input in the column of F_ref (F_ref = 0)
        applied, current = ref, current - p.nominal_mass * p.c_f * ref / p.nominal_thrust
    else:
        applied = current
    deriv = {
        "x": v,
        "v": (p.thrust * applied - f_load) / p.mass,
        "v_m": p.gv * (v - v_m) if p.gv is not None else None,
        "q_dob": p.g_dob * (p.nominal_thrust * current + p.g_dob * p.nominal_mass * v_m - q_dob),
        "q_rfob": p.g_rfob
        * (p.identified_thrust * current + p.g_rfob * p.identified_mass * v_m - q_rfob),
    }
    shape = np.broadcast_shapes(*(np.shape(deriv[name]) for name in names))
    rows = np.stack([np.broadcast_to(deriv[name], shape) for name in names], axis=-2)
    return rows, current, f_load_hat, names


def designed_loop_poles(mass, thrust, gv, alpha, g, c_f, d_env, k_env) -> np.ndarray:
    """Poles of a batch of designed loops with the velocity filter, shape ``(N, n)``.

    The designed loop of :func:`rfob_cli.synthesis.rules.design`: ``K_Fn =
    K_F``, ``M_mn = alpha M_m``, perfect identification (``M_hat = M_m``,
    ``K_F_hat = K_F``), ``g_DOB = g_RFOB = g``.  ``g`` and ``c_f`` are arrays
    of length ``N``; ``d_env`` and ``k_env`` scalars or arrays of length ``N``
    (a sweep); the rest scalars.  The same block equations as
    :func:`force_loop` (one code path), so the two cannot disagree.  With
    ``k_env`` zero everywhere the position state is left out, as there.
    """
    g = np.asarray(g, float).reshape(-1, 1)
    c_f = np.asarray(c_f, float).reshape(-1, 1)
    keep_x = bool(np.any(np.asarray(k_env) != 0.0))
    d_env, k_env = (np.asarray(x, float).reshape(-1, 1) if np.ndim(x) else float(x) for x in (d_env, k_env))
    p = _Blocks(mass, thrust, alpha * mass, thrust, mass, thrust, g, g, c_f, d_env, k_env, gv)
    rows, _, _, names = _rows(p, keep_x=keep_x)
    if g.size == 0:
        return np.zeros((0, len(names)), complex)
    return np.linalg.eigvals(rows[..., : len(names)])


def dc_gain(ss: StateSpace) -> float:
    """Steady-state gain ``F_load_hat / F_ref`` = ``D - C A^-1 B``."""
    return float((ss.D - ss.C @ np.linalg.solve(ss.A, ss.B))[0, 0])
