"""Closed-loop characteristic polynomials of the force loop, and their stability.

Two models of the loop of Fig. 4 (ideal velocity measurement):

* eq. (28), the designed loop: ``alpha = beta`` and ``g_DOB = g_RFOB = g``.
  Normalised by ``M_m`` as in docs/paper-notes.md (misprint 1)::

      s^3 + (alpha g + D/M) s^2 + (K/M + C_f alpha g D) s + C_f alpha g K

* eq. (7)-(8), the loop as built: any ``alpha``, ``beta``, ``g_DOB``,
  ``g_RFOB``.  ``1 + L_RFOB(s) = 0`` multiplied out gives the quartic::

      s (s + g_R) (M s^2 + (M alpha g_D + D) s + K)
        + C_f g_R (M_mn / K_Fn) (s + g_D) phi(s)

  with ``phi(s) = (M K_F_hat - M_hat K_F) s^2 + K_F_hat D s + K_F_hat K``.

With ``K_env = 0`` (damping environment) both polynomials have a root at
``s = 0`` that the numerator ``D s + K`` cancels: the position is not
regulated, only the force.  Those functions drop that root, so the returned
polynomial is the denominator of the force transfer function.

Stability is decided by the Routh-Hurwitz criterion on the coefficients,
not by the sign of computed roots.
"""

from __future__ import annotations



import numpy as np

from rfob_cli.records import frozen


def eq28_coefficients(mass, alpha_g, c_f, d_env, k_env):
    """``(a1, a2, a3)`` of the monic eq. (28) cubic ``s^3 + a1 s^2 + a2 s + a3``.

    With the ``M_m`` factor of the numerator restored (docs/paper-notes.md,
    misprint 1): ``a1 = alpha g + D/M``, ``a2 = K/M + C_f alpha g D``,
    ``a3 = C_f alpha g K``; the numerator is ``C_f alpha g (D s + K)``.
    Array-safe (the sweep evaluates it for many environments at once).
    """
    return (alpha_g + d_env / mass, k_env / mass + c_f * alpha_g * d_env, c_f * alpha_g * k_env)


def eq28_polynomial(
    mass: float, alpha_g: float, c_f: float, d_env: float, k_env: float
) -> np.ndarray:
    """Monic characteristic polynomial of the designed loop, eq. (28).

    Parameters
    ----------
    mass : float
        Motor mass ``M_m`` [kg].
    alpha_g : float
        The product ``alpha g`` [rad/s].
    c_f : float
        Force gain ``C_f`` [1/kg].
    d_env, k_env : float
        Environment damping [N s/m] and stiffness [N/m].

    Returns
    -------
    numpy.ndarray
        Coefficients, highest power first.  Cubic for ``k_env > 0``; for
        ``k_env == 0`` the quadratic of eq. (12) divided by ``M_m``.
    """
    coeffs = np.array([1.0, *eq28_coefficients(mass, alpha_g, c_f, d_env, k_env)])
    return _drop_origin_root(coeffs, k_env)


def eq8_polynomial(loop) -> np.ndarray:
    """Monic characteristic polynomial ``1 + L_RFOB(s) = 0`` of eq. (7)-(8).

    Parameters
    ----------
    loop : rfob_cli.loop.model.Loop
        The plant (``M_m``, ``K_F``), the DOB's nominal values, the RFOB's
        identified values, the two observer bandwidths, the force gain and
        the environment (ideal velocity).

    Returns
    -------
    numpy.ndarray
        Quartic coefficients (cubic for ``k_env == 0``), highest power first,
        normalised to a leading coefficient of one.
    """
    mass, thrust = loop.mass_kg, loop.thrust_n_per_a
    nominal_mass, nominal_thrust = loop.nominal_mass_kg, loop.nominal_thrust_n_per_a
    identified_mass, identified_thrust = loop.identified_mass_kg, loop.identified_thrust_n_per_a
    g_dob, g_rfob, c_f = loop.g_dob_rad_s, loop.g_rfob_rad_s, loop.c_f_per_kg
    d_env, k_env = loop.d_env_n_s_per_m, loop.k_env_n_per_m
    alpha = nominal_mass * thrust / (mass * nominal_thrust)
    # s (s + g_R) (M s^2 + (M alpha g_D + D) s + K)
    plant = np.polymul([1.0, g_rfob, 0.0], [mass, mass * alpha * g_dob + d_env, k_env])
    phi = np.array(
        [
            mass * identified_thrust - identified_mass * thrust,
            identified_thrust * d_env,
            identified_thrust * k_env,
        ]
    )
    forward = c_f * g_rfob * nominal_mass / nominal_thrust * np.polymul([1.0, g_dob], phi)
    coeffs = np.polyadd(plant, forward)
    coeffs = coeffs / coeffs[0]
    return _drop_origin_root(coeffs, k_env)


def _drop_origin_root(coeffs: np.ndarray, k_env: float) -> np.ndarray:
    # With K_env = 0 the constant term is exactly zero: s = 0 is the
    # unregulated position mode, cancelled by the numerator D s.
    if k_env == 0.0:
        return coeffs[:-1]
    return coeffs


@frozen
class RouthResult:
    """Verdict of the Routh-Hurwitz test.

    Attributes
    ----------
    stable : bool
        True when every root lies strictly in the open left half plane.
    sign_changes : int
        Sign changes in the first column (roots in the right half plane);
        -1 when the array could not be completed (a zero in the first
        column: a root on, or symmetric about, the imaginary axis).
    """

    stable: bool
    sign_changes: int


def routh_hurwitz(coeffs: np.ndarray | list[float]) -> RouthResult:
    """Routh-Hurwitz stability test of a real polynomial.

    Parameters
    ----------
    coeffs : array_like
        Coefficients, highest power first, leading coefficient non-zero.

    Returns
    -------
    RouthResult
        Strict (Hurwitz) stability and the number of right-half-plane roots.
    """
    a = np.asarray(coeffs, dtype=float)
    if a[0] < 0:
        a = -a
    n = a.size - 1
    if n == 0:
        return RouthResult(True, 0)
    width = n // 2 + 1
    rows = np.zeros((n + 1, width))
    rows[0, : len(a[0::2])] = a[0::2]
    rows[1, : len(a[1::2])] = a[1::2]
    # A first-column entry is taken as zero when it is lost in the rounding
    # of the two products it is the difference of (relative 1e-12).
    if rows[1, 0] == 0.0:
        return RouthResult(False, -1)
    for i in range(2, n + 1):
        pivot = rows[i - 1, 0]
        for j in range(width - 1):
            left = pivot * rows[i - 2, j + 1]
            right = rows[i - 2, 0] * rows[i - 1, j + 1]
            value = (left - right) / pivot
            if j == 0 and abs(value) <= 1e-12 * (abs(left) + abs(right)) / abs(pivot):
                return RouthResult(False, -1)
            rows[i, j] = value
    first = rows[:, 0]
    changes = int(np.sum(np.signbit(first[1:]) != np.signbit(first[:-1])))
    return RouthResult(changes == 0, changes)


def sorted_roots(coeffs: np.ndarray) -> np.ndarray:
    """Roots of a polynomial (leading zeros ignored), complex, sorted by real then imaginary part."""
    c = np.trim_zeros(np.asarray(coeffs, float), "f")
    if c.size <= 1:
        return np.zeros(0, complex)
    roots = np.roots(c).astype(complex)
    return roots[np.lexsort((roots.imag, roots.real))]
