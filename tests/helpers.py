"""Shared test helpers (imported by the test modules; tests/ is on sys.path)."""

import time
from html.parser import HTMLParser

import numpy as np


def match_poles(actual, expected, rtol=1e-7, atol=1e-6):
    """Assert two pole sets are equal as multisets (greedy nearest matching)."""
    actual = list(np.asarray(actual, complex))
    expected = list(np.asarray(expected, complex))
    assert len(actual) == len(expected), (actual, expected)
    for z in expected:
        dist = [abs(a - z) for a in actual]
        i = int(np.argmin(dist))
        assert dist[i] <= atol + rtol * abs(z), f"pole {z} not found in {actual}"
        actual.pop(i)


def eigenvalues_with_error_bounds(A, safety=1e3):
    """Eigenvalues of A and a first-order error bound for each.

    The bound is ``safety * eps * ||A||_F * kappa_i`` with ``kappa_i =
    1 / |y_i^H x_i|`` the eigenvalue condition number (unit left and right
    eigenvectors): near-defective modes get a wide bound, well-conditioned
    ones a tight one.
    """
    import scipy.linalg

    w, vl, vr = scipy.linalg.eig(A, left=True, right=True)
    vl = vl / np.linalg.norm(vl, axis=0)
    vr = vr / np.linalg.norm(vr, axis=0)
    with np.errstate(divide="ignore"):
        kappa = 1.0 / np.abs(np.sum(vl.conj() * vr, axis=0))
    bound = safety * np.finfo(float).eps * np.linalg.norm(A) * kappa
    return w, bound


def match_poles_bounded(expected, A, rtol=1e-9):
    """Every expected pole matches a distinct eigenvalue of A within its bound."""
    w, bound = eigenvalues_with_error_bounds(A)
    remaining = list(range(len(w)))
    assert len(expected) == len(w), (expected, w)
    for z in np.asarray(expected, complex):
        # nearest eigenvalue among those whose bound covers z
        inside = [j for j in remaining if abs(w[j] - z) <= bound[j] + rtol * abs(z)]
        assert inside, f"pole {z} not within bound of eigenvalues {w} (bounds {bound})"
        remaining.remove(min(inside, key=lambda j: abs(w[j] - z)))


# ---------------------------------------------------------------- identification data

# truth of the reference synthetic log (Table I plant plus friction)
M, KVSC, KCLMB, FD = 0.025, 0.5, 0.05, 0.1
D_ENV, K_ENV, X_ENV = 2.0, 6500.0, 0.002
KF = 0.5
VS = 1e-3
TS = 1e-4


def multisine(t, comps):
    x = np.zeros_like(t)
    v = np.zeros_like(t)
    a = np.zeros_like(t)
    for amp, f, ph in comps:
        w = 2 * np.pi * f
        x += amp * np.sin(w * t + ph)
        v += amp * w * np.cos(w * t + ph)
        a -= amp * w * w * np.sin(w * t + ph)
    return x, v, a


def synthetic_log(*, m=M, kvsc=KVSC, kclmb=KCLMB, fd=FD, d=D_ENV, k=K_ENV, kf=KF,
                  t_free=2.0, t_contact=2.0, contact_first=False):
    """Exact closed-form log: x(t) multisine, I(t) = (M x'' + F_frc + F_d +
    F_load)/K_F sampled at t_k (``current_hold="sampled"``).

    Free motion: 5 mm at 1 Hz, 1 mm at 3.7 Hz, 0.3 mm at 7.3 Hz (velocity
    reverses ~20 times per second); contact: x_env + 0.1 mm + 0.1 mm at
    11 Hz, 50 um at 37 Hz, 20 um at 83 Hz (F_load 0.8-3.1 N, always pushing).
    """
    n1 = int(round(t_free / TS))
    n2 = int(round(t_contact / TS))
    t = np.arange(n1 + n2) * TS
    x1, v1, a1 = multisine(t, [(5e-3, 1.0, 0.3), (1e-3, 3.7, 1.1), (3e-4, 7.3, 2.0)])
    x2, v2, a2 = multisine(t, [(1e-4, 11.0, 0.1), (5e-5, 37.0, 0.7), (2e-5, 83.0, 1.3)])
    contact = t >= t_contact if contact_first else t >= t_free
    if contact_first:
        contact = t < t_contact
    x = np.where(contact, X_ENV + 3e-4 + x2, x1)
    v = np.where(contact, v2, v1)
    a = np.where(contact, a2, a1)
    f_load = np.where(contact, d * v + k * (x - X_ENV), 0.0)
    force = m * a + kvsc * v + kclmb * np.tanh(v / VS) + fd + f_load
    return t, x, force / kf, contact, f_load




# ---------------------------------------------------------------- simulation loops


def controller_loop(plant, *, alpha, g_rad_s, force_gain_per_kg, beta=None, rfob_cutoff_rad_s=None,
                    velocity_cutoff_rad_s=1000.0, k_env=6500.0, d_env=2.0, **options):
    """A Loop on ``plant`` from the paper's design quantities (``M_mn = alpha M``,
    ``M_hat = M_mn/beta``); ``velocity_cutoff_rad_s = inf`` is ideal velocity."""
    from rfob_cli import Loop

    return Loop.from_gains(mass_kg=plant.mass_kg, thrust_n_per_a=plant.thrust_coefficient_n_per_a,
                           g_v_rad_s=velocity_cutoff_rad_s, d_env_n_s_per_m=d_env, k_env_n_per_m=k_env,
                           g_dob_rad_s=g_rad_s, c_f_per_kg=force_gain_per_kg, alpha=alpha, beta=beta,
                           g_rfob_rad_s=rfob_cutoff_rad_s, env="stiff-damping", **options)


def eq8_of(*, mass, thrust, nominal_mass, identified_mass, g_dob, g_rfob, c_f, d_env, k_env, **_):
    """eq. (8) of the loop given by its masses (``K_Fn = K_F_hat = K_F``)."""
    from rfob_cli import Loop
    from rfob_cli.loop.polynomials import eq8_polynomial

    loop = Loop.from_gains(mass_kg=mass, thrust_n_per_a=thrust, g_v_rad_s=1000.0, d_env_n_s_per_m=d_env,
                           k_env_n_per_m=k_env, g_dob_rad_s=g_dob, g_rfob_rad_s=g_rfob, c_f_per_kg=c_f,
                           alpha=nominal_mass / mass, beta=nominal_mass / identified_mass, env="stiff-damping")
    return eq8_polynomial(loop)


def stationary_end_log(still_samples=4000):
    """Free motion of :func:`synthetic_log`, then ``still_samples`` at rest
    (the current holds the disturbance ``F_d``): a log whose last
    forgetting window (mu = 0.99: 199 effective samples) has no excitation."""
    from rfob_cli.identification.logs import log_from_arrays

    t, x, cur, contact, _ = synthetic_log()
    keep = ~contact
    x, cur = x[keep], cur[keep]
    n = x.size + still_samples
    return log_from_arrays(np.arange(n) * TS, np.concatenate([x, np.full(still_samples, x[-1])]),
                           np.concatenate([cur, np.full(still_samples, FD / KF)]),
                           contact=np.zeros(n, dtype=bool))


def wait_for(condition, timeout=60.0):
    """Poll ``condition()`` every 10 ms until true (True) or ``timeout`` seconds pass (False)."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if condition():
            return True
        time.sleep(0.01)
    return False
def cli(*args):
    """``rfob ARGS`` in-process (typer's CliRunner), every argument as a string."""
    from typer.testing import CliRunner

    from rfob_cli.cli.app import app

    return CliRunner().invoke(app, [str(a) for a in args])


def one_error(result, pattern, stream="output"):
    """Exit 2, one line on ``stream`` (``output`` or ``stderr``) matching ``pattern``, no traceback;
    returns that line."""
    import re

    assert result.exit_code == 2, result.output
    assert result.exception is None or isinstance(result.exception, SystemExit), result.exception
    lines = [line for line in getattr(result, stream).splitlines() if line.strip()]
    assert len(lines) == 1, getattr(result, stream)
    assert re.search(pattern, lines[0]), lines[0]
    return lines[0]


class ReportPage(HTMLParser):
    """Sections, their table cells (text, data-value) row by row, and every img's attributes."""

    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.sections: list[str] = []
        self.rows: dict[str, list[list[tuple[str, str | None]]]] = {}
        self.images: list[dict[str, str]] = []
        self.figures: list[str] = []
        self.tags: list[str] = []
        self._section: str | None = None
        self._cell: list | None = None

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        self.tags.append(tag)
        if tag == "section":
            self._section = a.get("id")
            self.sections.append(self._section)
            self.rows[self._section] = []
        elif tag == "tr" and self._section:
            self.rows[self._section].append([])
        elif tag in ("td", "th") and self._section and self.rows[self._section]:
            self._cell = ["", a.get("data-value")]
        elif tag == "img":
            self.images.append(a)
        elif tag == "figure":
            self.figures.append(a.get("id"))

    def handle_data(self, data):
        if self._cell is not None:
            self._cell[0] += data

    def handle_endtag(self, tag):
        if tag in ("td", "th") and self._cell is not None:
            self.rows[self._section][-1].append((self._cell[0].strip(), self._cell[1]))
            self._cell = None
        elif tag == "section":
            self._section = None

    def row(self, section: str, first: str, nth: int = 0) -> list[tuple[str, str | None]]:
        """The ``nth`` row of ``section`` whose first cell reads ``first``."""
        found = [r for r in self.rows[section] if r and r[0][0] == first]
        assert len(found) > nth, f"no row {first!r} in #{section}"
        return found[nth]


def parse_report(page: str) -> ReportPage:
    """The sections, table cells and images of an ``rfob report`` page."""
    p = ReportPage()
    p.feed(page)
    return p


def covering_designs(inp, seed=0, jitter=0.02):
    """``(xi, second)`` over where the admissible set of ``inp`` can be: the objective search's own
    covering grid (:func:`rfob_cli.synthesis.objective._coarse`, 4x denser), jittered by ``+-jitter``
    in log coordinates (most of the search box itself is outside the set)."""
    from rfob_cli.synthesis import objective as ob

    (x_lo, x_hi), (s_lo, s_hi) = ob._bounds(inp)
    uu = ob._coarse(inp, np.log([x_lo, s_lo]), np.log([x_hi, s_hi]), np.array([True, True]), np.zeros(2), 4)
    uu = uu + np.random.default_rng(seed).uniform(-jitter, jitter, uu.shape)
    return np.exp(uu[:, 0]), np.exp(uu[:, 1])
