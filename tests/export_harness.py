"""Closed-loop harnesses for the exported controllers (shared by the export tests).

Each harness closes the exported controller (compiled C, or the generated
Python class) around the plant of the simulation kernel, sample by sample,
with the same plant integrator (semi-implicit Euler sub-steps), contact
detector and computation delay as ``_simkernel.c``, so that its current
commands can be compared with those of :func:`rfob_cli.simulate`.
"""

from __future__ import annotations

import importlib.util
import math
import os
import shutil
import subprocess
import sys
import sysconfig
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

import rfob_cli
from rfob_cli import Environment, Plant, Reference, SimulationSettings


@dataclass(frozen=True)
class Case:
    """A loop, the true system and a run, as the simulation takes them."""

    name: str
    loop: object
    plant: Plant
    environment: Environment
    gap_m: float = 0.0
    duration_s: float = 0.15
    substeps: int = 10
    reference: Reference = Reference()

    def with_method(self, spec: str, delay: int) -> "Case":
        fields = rfob_cli.discretization_spec("discretization", spec)
        return replace(self, loop=replace(self.loop, delay_samples=delay, **fields))

    @property
    def settings(self) -> SimulationSettings:
        return SimulationSettings(duration_s=self.duration_s, substeps=self.substeps, initial_gap_m=self.gap_m)

    def reference_samples(self) -> np.ndarray:
        ts = self.loop.sample_time_s  # the settings take the loop's (SimulationSettings.n_samples)
        return self.reference.sample(np.arange(int(round(self.duration_s / ts))) * ts)

    def simulate(self):
        return rfob_cli.simulate(self.loop, self.plant, self.environment, self.reference, self.settings)


def compiler() -> str | None:
    """The C compiler the kernel extension is built with (sysconfig's CC), else ``cc`` on PATH."""
    cc = (sysconfig.get_config_var("CC") or "").split()
    for candidate in ([cc[0]] if cc else []) + ["cc", "gcc", "clang"]:
        path = shutil.which(candidate)
        if path:
            return path
    return None


def _lit(x: float) -> str:
    return repr(float(x)) if math.isfinite(x) else "HUGE_VAL"


def _defines(case: Case) -> dict[str, str]:
    p, e, lp = case.plant, case.environment, case.loop
    x0 = e.position_m - case.gap_m
    return {
        "M": _lit(p.mass_kg), "KF": _lit(p.thrust_coefficient_n_per_a), "KVF": _lit(p.viscous_friction_n_s_per_m),
        "KCF": _lit(p.coulomb_friction_n), "IVS": _lit(1.0 / p.coulomb_smoothing_m_per_s),
        "FEXT": _lit(p.external_force_n), "K": _lit(e.stiffness_n_per_m), "D": _lit(e.damping_n_s_per_m),
        "XENV": _lit(e.position_m), "UNI": "1" if e.contact == "unilateral" else "0",
        "TS": _lit(lp.sample_time_s), "NSUB": str(case.substeps), "DELAY": str(lp.delay_samples),
        "X0": _lit(x0), "MODE0": "1" if case.gap_m == 0 else "0",
        "XT": _lit(e.position_m + case.settings.approach_overtravel_m),
    }


HARNESS_C = r"""
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include "rfob_ctrl.h"
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC optimize("fp-contract=off")
#endif
static double envf(double x, double v)
{
    if (UNI) {
        if (x < XENV) return 0.0;
        double f = D * v + K * (x - XENV);
        return f > 0.0 ? f : 0.0;
    }
    return D * v + K * (x - XENV);
}
static double ssign(double z) { return fabs(z) < 3.7252902984619141e-09 ? z : tanh(z); }
int main(int argc, char **argv)
{
    long n, k, j;
    FILE *f = fopen(argv[1], "rb");
    if (!f || argc < 4) return 2;
    n = atol(argv[3]);
    double *ref = malloc(n * sizeof(double)), *out = malloc(3 * n * sizeof(double));
    if (fread(ref, sizeof(double), n, f) != (size_t)n) return 3;
    fclose(f);
    double x = X0, v = 0.0, dl[9] = {0};
    int mode = MODE0;
    long kc = mode ? 0 : -1;
    double h = TS / (double)NSUB, hM = h / M;
    rfob_ctrl_state s;
    rfob_ctrl_init(&s, (rfob_real)X0);
    for (k = 0; k < n; ++k) {
        if (!mode && x >= XENV) { mode = 1; kc = k; }
        double I = mode ? (double)rfob_ctrl_step(&s, (rfob_real)x, (rfob_real)ref[k - kc])
                        : (double)rfob_ctrl_step_approach(&s, (rfob_real)x, (rfob_real)XT);
        out[3 * k] = I; out[3 * k + 1] = s.F_load_hat; out[3 * k + 2] = s.F_dis_hat;
        double Iapp = I;
        if (DELAY > 0) {
            Iapp = dl[DELAY - 1];
            for (j = DELAY - 1; j > 0; --j) dl[j] = dl[j - 1];
            dl[0] = I;
        }
        double u = KF * Iapp + FEXT;
        for (j = 0; j < NSUB; ++j) {
            double fl = envf(x, v);
            double ff = KVF * v;
            if (KCF != 0.0) ff += KCF * ssign(v * IVS);
            v = v + hM * (u - fl - ff);
            x = x + h * v;
        }
    }
    f = fopen(argv[2], "wb");
    if (!f || fwrite(out, sizeof(double), 3 * n, f) != (size_t)(3 * n)) return 4;
    fclose(f);
    return 0;
}
"""


def run_c(case: Case, sources: dict[str, str], workdir: Path) -> np.ndarray:
    """Compile the exported C with the harness and run it: columns I, F_load_hat, F_dis_hat."""
    cc = compiler()
    assert cc is not None
    for name, text in sources.items():
        (workdir / name).write_text(text)
    defines = "".join(f"#define {k} {v}\n" for k, v in _defines(case).items())
    (workdir / "harness.c").write_text(defines + HARNESS_C)
    exe = workdir / "harness"
    cmd = [cc, "-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-pedantic", "-o", str(exe),
           str(workdir / "harness.c"), str(workdir / "rfob_ctrl.c"), "-lm"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    ref = case.reference_samples()
    (workdir / "ref.bin").write_bytes(np.ascontiguousarray(ref, dtype="<f8").tobytes())
    proc = subprocess.run([str(exe), str(workdir / "ref.bin"), str(workdir / "out.bin"), str(ref.size)],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    return np.frombuffer((workdir / "out.bin").read_bytes(), dtype="<f8").reshape(-1, 3)


def load_python(source: str, workdir: Path):
    """Import the generated ``rfob_ctrl.py`` from ``workdir``; returns the module."""
    path = workdir / "rfob_ctrl.py"
    path.write_text(source)
    spec = importlib.util.spec_from_file_location(f"rfob_ctrl_{abs(hash(str(workdir)))}", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def run_python(case: Case, module) -> np.ndarray:
    """The generated Python controller in closed loop with the kernel's plant (pure Python)."""
    d = {k: v for k, v in _defines(case).items()}
    p, e = case.plant, case.environment
    m, kf, kvf, kcf = p.mass_kg, p.thrust_coefficient_n_per_a, p.viscous_friction_n_s_per_m, p.coulomb_friction_n
    ivs, fext = 1.0 / p.coulomb_smoothing_m_per_s, p.external_force_n
    k_env, d_env, xenv, uni = e.stiffness_n_per_m, e.damping_n_s_per_m, e.position_m, e.contact == "unilateral"
    ts, nsub, delay = case.loop.sample_time_s, case.substeps, case.loop.delay_samples
    x = e.position_m - case.gap_m
    xt = float(d["XT"])
    v = 0.0
    mode = case.gap_m == 0
    kc = 0 if mode else -1
    dl = [0.0] * 9
    h = ts / float(nsub)
    hm = h / m
    ctrl = module.RfobController(x)
    ref = case.reference_samples().tolist()
    out = np.empty((len(ref), 3))
    for k in range(len(ref)):
        if not mode and x >= xenv:
            mode, kc = True, k
        i = ctrl.step(x, ref[k - kc]) if mode else ctrl.step_approach(x, xt)
        out[k] = (i, ctrl.f_load_hat, ctrl.f_dis_hat)
        iapp = i
        if delay:
            iapp = dl[delay - 1]
            dl[1:delay] = dl[0:delay - 1]
            dl[0] = i
        u = kf * iapp + fext
        for _ in range(nsub):
            if uni:
                fl = 0.0 if x < xenv else max(d_env * v + k_env * (x - xenv), 0.0)
            else:
                fl = d_env * v + k_env * (x - xenv)
            ff = kvf * v
            if kcf != 0.0:
                z = v * ivs
                ff += kcf * (z if abs(z) < 3.7252902984619141e-09 else math.tanh(z))
            v = v + hm * (u - fl - ff)
            x = x + h * v
    return out


def in_ci() -> bool:
    """Whether the tests run in CI (where a missing compiler is a failure, not a skip)."""
    return bool(os.environ.get("CI"))


__all__ = ["Case", "compiler", "run_c", "run_python", "load_python", "in_ci", "sys"]
