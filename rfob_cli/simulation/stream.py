"""A run longer than the memory budget, streamed: its summary and its CSV in chunks.

:func:`rfob_cli.simulation.run.simulate` keeps every trace of a run in
memory (about :data:`~rfob_cli.simulation.run.TRACE_BYTES_PER_SAMPLE` bytes
a sample), so it refuses a run whose traces exceed the memory budget
(:data:`rfob_cli.loop.validation.MEMORY_BUDGET_BYTES`; 3.1e6 samples).
:func:`simulate_streamed` runs such a run (up to the simulator's 1e8
samples) with one chunk of traces in memory and gives the numbers
:func:`~rfob_cli.simulation.run.simulate` and
:func:`~rfob_cli.simulation.run.validate` would give (bit for bit,
``tests/test_simulation.py``), and optionally writes the CSV that
``SimulationResult.columns`` would give, byte for byte.

How
---
The kernel runs in chunks of ``chunk_samples`` samples
(:func:`rfob_cli.simulation.kernel.run_stream`: the very calls of an
in-memory run, the same traces); the force reference and the sensor noise
are drawn a chunk at a time (the noise generator gives the same numbers
drawn in pieces as at once).  Each chunk is folded into running aggregates:

* events (contact, impact, divergence) as the kernel merges them;
* the model response from contact (:class:`rfob_cli.numerics.linalg.ResponseStream`:
  the blocks of the whole response, so its numbers);
* the deviations' RMS by numpy's own pairwise summation, reproduced over
  the chunks (:class:`PairwiseSum`), their maxima, and every step metric of
  :func:`rfob_cli.numerics.stepinfo.step_info` from its definition (first
  crossings, extrema, the last sample outside the band, the mean of the
  last 5 %), with the length of the record known from the contact sample;
* for a run that diverges, each signal's largest finite magnitude by
  chunk and the kernel's state at each chunk's start: the growth rate needs
  the first sample within six decades of the largest, found by running the
  one chunk that holds it again.

With a CSV file the run is made twice: the first pass gives the summary
(the model column of a run that diverges is ``nan`` throughout, which is
only known at its end); the second writes the file through
:func:`rfob_cli.io.csvfiles.write_csv_blocks` (temporary file beside
the target, removed on an error or a signal; links, FIFOs and devices as
every output).  Peak memory is a few chunks of traces (about 150 B a
sample of a chunk: 40 MB at the default 2**18 samples) whatever the
duration.
"""

from __future__ import annotations

import math
import time as _time
from dataclasses import replace
from typing import Callable, Optional

import numpy as np

from rfob_cli.errors import InvalidInputError
from rfob_cli.loop.model import Environment, Loop, Plant
from rfob_cli.loop.validation import MEMORY_BUDGET_BYTES, invalid, over_budget
from rfob_cli.numerics.linalg import ResponseStream
from rfob_cli.numerics.stepinfo import StepInfo
from rfob_cli.records import frozen
from rfob_cli.simulation import kernel as simkernel
from rfob_cli.simulation.run import (CSV_COLUMNS, TRACE_BYTES_PER_SAMPLE, TRACE_COLUMNS, ClosedLoopModel,
                                     Divergence, Reference, Sensor, SimulationSettings, ValidationReport,
                                     ValidationTolerance, _defaults, _discretise, _early_reasons, _judgeable,
                                     _judged, _SIGNAL_TRACE, _unjudged, _validate, divergence_of, initial_state,
                                     kernel_parameters, run_summary)

__all__ = ["SimulationSummary", "StreamedSimulation", "simulate_streamed", "exceeds_memory",
           "trace_memory_bytes", "memory_refusal", "PairwiseSum", "DEFAULT_CHUNK_SAMPLES"]

#: Samples a chunk of a streamed run (a multiple of the model response's 256-sample blocks).
DEFAULT_CHUNK_SAMPLES = 1 << 18



@frozen
class SimulationSummary:
    """A streamed run without its traces: the events and last values of a
    :class:`~rfob_cli.simulation.run.SimulationResult`.

    Attributes
    ----------
    samples : int
        Samples run (fewer than asked when the run diverged).
    final_force_load_n, final_force_load_hat_n : float
        True force and RFOB estimate at the last sample.
    contact_index, contact_time_s, impact_force_n, impact_time_s, divergence
        As in :class:`~rfob_cli.simulation.run.SimulationResult`.
    plant, environment, loop, ideal_velocity, reference, sensor, settings, backend, wall_time_s
        As in :class:`~rfob_cli.simulation.run.SimulationResult` (``wall_time_s``: the first pass).
    chunk_samples : int
        Samples a chunk.
    """

    samples: int
    final_force_load_n: float
    final_force_load_hat_n: float
    contact_index: int
    contact_time_s: float
    impact_force_n: float
    impact_time_s: float
    divergence: Optional[Divergence]
    plant: Plant
    environment: Environment
    loop: Loop
    ideal_velocity: bool
    reference: Reference
    sensor: Sensor
    settings: SimulationSettings
    backend: str
    wall_time_s: float
    chunk_samples: int

    @property
    def diverged(self) -> bool:
        """Whether the run was stopped as unstable."""
        return self.divergence is not None

    def summary(self) -> dict:
        """The scalars of :meth:`SimulationResult.summary`, the same numbers."""
        return run_summary(self, self.samples, self.final_force_load_n, self.final_force_load_hat_n)


@frozen(eq=False)
class StreamedSimulation:
    """What :func:`simulate_streamed` gives.

    Attributes
    ----------
    result : SimulationSummary
    report : ValidationReport
        As :func:`~rfob_cli.simulation.run.validate` gives it, but without
        its two per-sample arrays (``time_s`` and ``model_force_n`` are
        empty: the model response went to the CSV's ``force_model_n``).
    csv_path : str or None
        The file written (None: none asked for).
    """

    result: SimulationSummary
    report: ValidationReport
    csv_path: Optional[str]


def trace_memory_bytes(loop: Loop, settings: Optional[SimulationSettings] = None) -> float:
    """Memory the traces of :func:`~rfob_cli.simulation.run.simulate` would take [bytes]
    (``nan`` for settings it refuses anyway: it names the value).

    Examples
    --------
    >>> from rfob_cli import SimulationSettings, design, trace_memory_bytes
    >>> round(trace_memory_bytes(design().loop, SimulationSettings(duration_s=10000.0)) / 1e9, 3)  # GB
    14.4
    """
    settings = SimulationSettings() if settings is None else settings
    ts = loop.sample_time_s if settings.sample_time_s is None else settings.sample_time_s
    try:
        samples = float(settings.duration_s) / float(ts)
    except (TypeError, ValueError, ZeroDivisionError, OverflowError):
        return math.nan
    return samples * TRACE_BYTES_PER_SAMPLE if math.isfinite(samples) and samples > 0 else math.nan


def exceeds_memory(loop: Loop, settings: Optional[SimulationSettings] = None) -> bool:
    """Whether :func:`~rfob_cli.simulation.run.simulate` refuses the run for its memory
    (:data:`~rfob_cli.loop.validation.MEMORY_BUDGET_BYTES`): what :func:`simulate_streamed` runs.

    Examples
    --------
    >>> from rfob_cli import SimulationSettings, design, exceeds_memory
    >>> loop = design().loop
    >>> exceeds_memory(loop, SimulationSettings(duration_s=10.0)), exceeds_memory(loop, SimulationSettings(duration_s=1000.0))
    (False, True)
    """
    return trace_memory_bytes(loop, settings) > MEMORY_BUDGET_BYTES


def memory_refusal(loop: Loop, settings: Optional[SimulationSettings] = None) -> str:
    """Why the traces of a run do not fit in memory (the words of
    :func:`~rfob_cli.simulation.run.simulate`'s refusal), and the longest duration that fits.

    Examples
    --------
    >>> from rfob_cli import SimulationSettings, design, memory_refusal
    >>> memory_refusal(design().loop, SimulationSettings(duration_s=10000.0))
    '1e+08 samples (Ts = 0.0001 s) need about 14.4 GB in memory, over the budget of 450 MB (at most 3.12e+06, --duration 312.5 s)'
    """
    settings = SimulationSettings() if settings is None else settings
    ts = loop.sample_time_s if settings.sample_time_s is None else settings.sample_time_s
    text = over_budget(f"samples (Ts = {ts:g} s)", settings.duration_s / ts, TRACE_BYTES_PER_SAMPLE)
    most = MEMORY_BUDGET_BYTES // TRACE_BYTES_PER_SAMPLE * ts
    return text[:-1] + f", --duration {most:.4g} s)"


# --------------------------------------------------------------------------
# sources: the reference and the noise, a chunk at a time
# --------------------------------------------------------------------------

class _ReferenceSource:
    """``ref[a:b]``: ``reference.sample(np.arange(n) * ts)[a:b]`` without the whole array."""

    def __init__(self, reference: Reference, ts: float, n: int) -> None:
        self.reference, self.ts, self.n = reference, ts, n

    def __getitem__(self, sl: slice) -> np.ndarray:
        return self.reference.sample(np.arange(sl.start, min(sl.stop, self.n)) * self.ts)


class _NoiseSource:
    """``noise[0, a:b]``: the run's noise (``default_rng(seed).standard_normal(n) * std``) drawn in
    order, a piece at a time (the generator's numbers do not depend on how they are drawn)."""

    def __init__(self, sensor: Sensor) -> None:
        self.rng = np.random.default_rng(sensor.seed)
        self.std = sensor.noise_std_m
        self.next = 0

    def __getitem__(self, key) -> np.ndarray:
        _, sl = key
        if sl.start != self.next:
            raise RuntimeError(f"noise drawn out of order: samples {sl.start} on, {self.next} expected")
        v = self.rng.standard_normal(sl.stop - sl.start)
        v *= self.std
        self.next = sl.stop
        return v.reshape(1, -1)

    def checkpoint(self):
        return self.next, self.rng.bit_generator.state

    def restore(self, cp) -> None:
        self.next, self.rng.bit_generator.state = cp[0], cp[1]


# --------------------------------------------------------------------------
# aggregates
# --------------------------------------------------------------------------

class PairwiseSum:
    """``np.add.reduce`` of ``n`` values given in pieces, bit for bit.

    numpy sums a float64 array pairwise: a range of more than 128 values
    is split at ``n2 = n // 2`` rounded down to a multiple of 8, and the two
    halves' sums added; up to 128 values are summed by an unrolled loop.
    The same tree is evaluated here over the pieces as they come, each node
    that lies in the values at hand summed by numpy itself (which gives the
    node's sum: the sign of a zero aside, which no nonzero sum depends on and
    the final ``0.0 +`` of a reduction clears), so that the result equals
    ``np.add.reduce`` of the values joined.  At most a leaf (128 values) is
    held between pieces.

    Examples
    --------
    >>> import numpy as np
    >>> x = np.random.default_rng(1).standard_normal(10007)
    >>> s = PairwiseSum(x.size)
    >>> for a in range(0, x.size, 1000):
    ...     s.add(x[a:a + 1000])
    >>> bool(s.result() == np.add.reduce(x))
    True
    """

    def __init__(self, n: int) -> None:
        self.n = int(n)
        self._buf = np.empty(0)
        self._b0 = 0          # index of the first value in _buf
        self._stack = []      # open nodes: [start, length, length of the left child, its sum or None]
        self._cur = (0, self.n)
        self._total = None if self.n else np.float64(0.0)

    def add(self, values) -> None:
        """Give the next values (in order; the total given must not exceed ``n``)."""
        if self._total is not None:
            return
        values = np.asarray(values, dtype=np.float64).reshape(-1)
        buf = np.concatenate([self._buf, values]) if self._buf.size else values
        b0 = self._b0
        b1 = b0 + buf.size
        cs, cn = self._cur
        stack = self._stack
        while True:
            if cs + cn <= b1:  # the node's values are all here
                val = np.add.reduce(buf[cs - b0:cs - b0 + cn])
                while True:  # hand its sum up the tree
                    if not stack:
                        self._total = val
                        break
                    top = stack[-1]
                    if top[3] is None:
                        top[3] = val
                        cs, cn = top[0] + top[2], top[1] - top[2]
                        break
                    val = top[3] + val
                    stack.pop()
                if self._total is not None:
                    break
            elif cn <= 128:
                break  # a leaf not complete: wait for more values
            else:
                n2 = cn // 2
                n2 -= n2 % 8
                stack.append([cs, cn, n2, None])
                cn = n2
        self._cur = (cs, cn)
        if self._total is None:
            self._buf = buf[cs - b0:].copy()
            self._b0 = cs
        else:
            self._buf = np.empty(0)

    def result(self) -> np.float64:
        """The sum, as ``np.add.reduce`` gives it (nan before all ``n`` values are given)."""
        if self._total is None:
            return np.float64(math.nan)
        return np.float64(0.0) + self._total


class _StepStream:
    """:func:`rfob_cli.numerics.stepinfo.step_info` of ``y`` against ``tau = arange(n) * ts``
    (``initial_value=0``, ``final_value=reference=final``), then ``_measured_final`` (the mean of
    the last ``tail`` samples), over ``n`` values given in pieces: the same numbers."""

    def __init__(self, n: int, final: float, ts: float, tol: ValidationTolerance, tail: int) -> None:
        self.n, self.final, self.ts, self.tol, self.tail = n, final, ts, tol, tail
        self.amp = abs(final - 0.0)
        self.sgn = 1.0 if final >= 0.0 else -1.0
        self.k = 0
        self.finite = True
        self.peak, self.ipk = None, -1
        self.crossing = {}              # level -> first time s >= level
        self.s_prev = None
        self.y_prev = None
        self.s_max = self.neg_s_max = -math.inf
        self.last_out = -1
        self.i90 = None
        self.seg_min, self.seg_max = math.inf, -math.inf
        self.tail_sum = PairwiseSum(tail)

    def _t(self, i: int) -> float:
        return float(np.float64(i) * self.ts)

    def add(self, y: np.ndarray) -> None:
        k0, m = self.k, y.size
        if not m:
            return
        self.k += m
        if self.k > self.n - self.tail:
            self.tail_sum.add(y[max(0, self.n - self.tail - k0):])
        if self.finite and not np.all(np.isfinite(y)):
            self.finite = False
        dev0 = np.abs(y - 0.0)
        i = int(np.argmax(dev0))
        v = dev0[i]
        if self.peak is None or (not math.isnan(self.peak) and (math.isnan(v) or v > self.peak)):
            self.peak, self.ipk = float(v), k0 + i
        if not (self.amp > 0.0) or not self.finite:
            self.y_prev = y[-1]
            return
        s = self.sgn * (y - 0.0) / self.amp
        for level in self.tol_levels():
            if level in self.crossing:
                continue
            above = s >= level
            j = int(np.argmax(above))
            if not above[j]:
                continue
            g = k0 + j
            if g == 0:
                t = self._t(0)
            else:
                s0 = float(s[j - 1]) if j else float(self.s_prev)
                s1 = float(s[j])
                frac = (level - s0) / (s1 - s0) if s1 != s0 else 1.0
                t = self._t(g - 1) + frac * (self._t(g) - self._t(g - 1))
            self.crossing[level] = t
            if level == 0.9:  # the extrema after the rise start at searchsorted(t, t_hi)
                i90 = g - 1 if g and not self._t(g - 1) < t else (g if not self._t(g) < t else g + 1)
                self.i90 = min(max(i90, 0), self.n - 1)
                if self.i90 < k0:  # the sample before this piece
                    self.seg_min = min(self.seg_min, float(self.y_prev))
                    self.seg_max = max(self.seg_max, float(self.y_prev))
        if self.i90 is not None and self.i90 < self.k:
            seg = y[max(self.i90 - k0, 0):]
            if seg.size:
                self.seg_min = min(self.seg_min, float(np.min(seg)))
                self.seg_max = max(self.seg_max, float(np.max(seg)))
        self.s_max = max(self.s_max, float(np.max(s)))
        self.neg_s_max = max(self.neg_s_max, float(np.max(-s)))
        outside = np.flatnonzero(np.abs(s - 1.0) > self.tol.settling_band)
        if outside.size:
            self.last_out = k0 + int(outside[-1])
        self.s_prev = s[-1]
        self.y_prev = y[-1]

    @staticmethod
    def tol_levels():
        return (0.1, 0.9)  # step_info's rise_limits

    def info(self) -> StepInfo:
        nan, n = math.nan, self.n
        if n < 2:  # as step_info
            raise ValueError("t and y must be 1-D arrays of the same length >= 2")
        yf = float(self.final)
        sse = float(self.final) - yf
        peak, peak_t = float(self.peak), float(self._t(self.ipk) - self._t(0))
        value = float(self.tail_sum.result() / self.tail)
        if not (self.amp > 0.0) or not self.finite:
            info = StepInfo(nan, nan, nan, nan, nan, nan, peak, peak_t, yf, sse, False)
        else:
            t_lo, t_hi = self.crossing.get(0.1, nan), self.crossing.get(0.9, nan)
            over = max(0.0, self.s_max - 1.0) * 100.0
            under = max(0.0, self.neg_s_max) * 100.0
            last_out = self.last_out
            if last_out < 0:
                settling = 0.0
            elif last_out == n - 1:
                settling = nan
            else:
                settling = float(self._t(last_out + 1) - self._t(0))
            tail = n - 1 - last_out
            settled = last_out < n - 1 and tail >= max(1, int(self.tol.settled_tail_fraction * n))
            smin, smax = (nan, nan) if math.isnan(t_hi) else (self.seg_min, self.seg_max)
            info = StepInfo(t_hi - t_lo, settling, smin, smax, over, under, peak, peak_t, yf, sse, bool(settled))
        return replace(info, steady_state_value=value, steady_state_error=self.final - value)


class _Deviation:
    """RMS (``sqrt(mean(d * d))``, numpy's summation) and max ``|d|`` of a deviation given in pieces."""

    def __init__(self, n: int) -> None:
        self.n = n
        self.squares = PairwiseSum(n)
        self.max = None

    def add(self, d: np.ndarray) -> None:
        if not d.size:
            return
        self.squares.add(d * d)
        m = np.max(np.abs(d))
        self.max = m if self.max is None else np.maximum(self.max, m)

    def figures(self):
        return float(np.sqrt(self.squares.result() / self.n)), float(self.max)


def _model_streams(model, ts: float, n: int):
    """Streams of the model's estimate and true-force responses to ``n`` samples (one object
    for both when they are the same response, eq. (28)); ``response(u)`` / ``finish()``."""
    if isinstance(model, ClosedLoopModel):
        phi, gam, c = _discretise(model, float(ts))
        s = ResponseStream(phi, gam, c, n)
        return s, None
    model._check(ts)
    sl = model.sampled
    return (_Feedthrough(ResponseStream(sl.a, sl.b[:, 0], sl.c_estimate[0], n), float(sl.d_estimate[0, 0])),
            _Feedthrough(ResponseStream(sl.a, sl.b[:, 0], sl.c[0], n), float(sl.d[0, 0])))


class _Feedthrough:
    """A :class:`ResponseStream` plus ``d u`` (the sampled loop's ``+ d[0, 0] * u``)."""

    def __init__(self, stream: ResponseStream, d: float) -> None:
        self.stream, self.d = stream, d
        self._u = np.empty(0)

    def response(self, u):
        u = np.asarray(u, dtype=np.float64)
        self._u = np.concatenate([self._u, u])
        y = self.stream.response(u)
        return self._emit(y)

    def finish(self):
        return self._emit(self.stream.finish())

    def _emit(self, y):
        out = y + self.d * self._u[:y.size]
        self._u = self._u[y.size:]
        return out


class _ModelSource:
    """The model's responses from contact (``ym``, ``yt``) for the next samples, computed from the
    reference (what the kernel plays from contact) ahead of the run."""

    def __init__(self, model, reference: Reference, ts: float, n: int) -> None:
        self.est, self.true = _model_streams(model, ts, n)
        self.ref = _ReferenceSource(reference, ts, n)
        self.n, self.fed = n, 0
        self.ym = np.empty(0)
        self.yt = np.empty(0)

    def take(self, count: int):
        while self.ym.size < count and (self.fed < self.n or self.est is not None):
            if self.fed < self.n:
                b = min(self.n, self.fed + max(count, 4096))
                u = self.ref[self.fed:b]
                self.fed = b
                pieces = [(self.est.response(u), None if self.true is None else self.true.response(u))]
            else:
                pieces = [(self.est.finish(), None if self.true is None else self.true.finish())]
                self.est = None
            for ym, yt in pieces:
                self.ym = np.concatenate([self.ym, ym])
                self.yt = np.concatenate([self.yt, ym if yt is None else yt])
        ym, yt = self.ym[:count], self.yt[:count]
        self.ym, self.yt = self.ym[count:], self.yt[count:]
        return ym, yt


class _Judgement:
    """The comparison with the model of a run from contact (``n`` samples), in pieces."""

    def __init__(self, model, reference: Reference, ts: float, n: int, tol: ValidationTolerance) -> None:
        self.model_source = _ModelSource(model, reference, ts, n)
        self.n = n
        self.dev_h, self.dev_t = _Deviation(n), _Deviation(n)
        self.final = reference.final_value()
        self.steps = None
        if math.isfinite(self.final):
            tail = max(1, int(0.05 * n))
            self.steps = tuple(_StepStream(n, self.final, ts, tol, tail) for _ in range(3))

    def add(self, fh: np.ndarray, ft: np.ndarray) -> None:
        # computed before the run's end is known: a run that then diverges (whose model's overflows
        # would warn here, where the in-memory run never computes it) is not judged on them
        with np.errstate(all="ignore"):
            ym, yt = self.model_source.take(fh.size)
            self.dev_h.add(fh - ym)
            self.dev_t.add(ft - yt)
            if self.steps is not None:
                for st, y in zip(self.steps, (fh, ft, ym)):
                    st.add(y)

    def report(self, reasons, model, poles, scale, tol) -> ValidationReport:
        deviations = (*self.dev_h.figures(), *self.dev_t.figures())
        steps = None if self.steps is None else tuple(st.info() for st in self.steps)
        empty = np.empty(0)
        return _judged(reasons, model, poles, scale, tol, empty, empty, deviations, self.final, steps)


# --------------------------------------------------------------------------
# the run
# --------------------------------------------------------------------------

def simulate_streamed(loop: Loop, plant: Optional[Plant] = None,
                      environment: Optional[Environment] = None,
                      reference: Optional[Reference] = None,
                      settings: Optional[SimulationSettings] = None,
                      sensor: Optional[Sensor] = None, *,
                      model=None,
                      tolerance: Optional[ValidationTolerance] = None,
                      ideal_velocity: bool = False,
                      csv_path=None,
                      chunk_samples: int = DEFAULT_CHUNK_SAMPLES,
                      progress: Optional[Callable[[int], None]] = None) -> StreamedSimulation:
    """Simulate and validate a run of any allowed length in bounded memory.

    The numbers of ``validate(simulate(...), model, tolerance)`` (and of
    the result's ``summary()``), for runs that
    :func:`~rfob_cli.simulation.run.simulate` refuses for their memory too;
    with ``csv_path`` the CSV of ``result.columns(report.model_force_n)``,
    byte for byte.  The memory held is a few chunks of traces, whatever the
    duration (see the module docstring).

    Parameters
    ----------
    loop, plant, environment, reference, settings, sensor, ideal_velocity
        As for :func:`~rfob_cli.simulation.run.simulate` (validated by its
        rules, all but the memory limit).
    model : ClosedLoopModel or SampledLoopModel, optional
        As for :func:`~rfob_cli.simulation.run.validate` (default
        ``ClosedLoopModel.from_loop`` of the true plant and environment).
    tolerance : ValidationTolerance, optional
    csv_path : str or path-like, optional
        Write the traces here (a second pass of the kernel).
    chunk_samples : int
        Samples a chunk (>= 1; memory grows with it, not with the duration).
    progress : callable, optional
        Called with the samples of each chunk done (both passes).

    Returns
    -------
    StreamedSimulation

    Raises
    ------
    InvalidInputError
        A parameter out of range, or the C kernel is not compiled (the
        streamed run needs it).
    rfob_cli.io.files.OutputError
        The CSV cannot be written (no temporary file is left).

    Examples
    --------
    >>> from rfob_cli import SimulationSettings, design, simulate_streamed
    >>> run = simulate_streamed(design().loop, settings=SimulationSettings(duration_s=0.3), chunk_samples=1000)
    >>> run.result.samples, run.report.validated
    (3000, True)
    """
    plant, environment, reference, settings, sensor = _defaults(
        loop, plant, environment, reference, settings, sensor)
    _validate(plant, environment, loop, reference, sensor, settings, ideal_velocity, memory=False)
    if isinstance(chunk_samples, bool) or not isinstance(chunk_samples, (int, np.integer)) or chunk_samples < 1:
        invalid("chunk_samples", chunk_samples, "an integer >= 1")
    if not simkernel.kernel_available():
        raise InvalidInputError(f"{memory_refusal(loop, settings)}, and streaming the run needs the compiled C "
                                "kernel (rfob_cli/simulation/_simkernel.c), which is not loaded: reinstall rfob "
                                "with a C compiler")
    if model is None:
        model = ClosedLoopModel.from_loop(loop, plant, environment)
    tol = ValidationTolerance() if tolerance is None else tolerance
    ts, n = settings.sample_time_s, settings.n_samples
    # a kernel call holds back a signal until it returns: at most CHUNK_SUBSTEPS plant sub-steps a call,
    # as in simulate() (at --substeps 3000 a 2**18-sample call held Ctrl-C for 4.8 s)
    chunk = min(int(chunk_samples), max(1, simkernel.CHUNK_SUBSTEPS // int(settings.substeps)))
    params = kernel_parameters(plant, environment, loop, settings, reference.scale(), sensor, ideal_velocity)
    x0 = initial_state(environment, settings)

    t0 = _time.perf_counter()
    noise = _NoiseSource(sensor) if sensor.noise_std_m > 0 else None
    first = _FirstPass(n, ts, model, reference, tol, (None, x0.copy(), None if noise is None else noise.checkpoint()))
    run = _drive(params, x0, n, reference, ts, noise, chunk, first.add, progress)
    wall = _time.perf_counter() - t0

    def growth(signal):
        return first.growth_rate(signal, run, lambda k0, kc, state, cp, on_chunk: _drive(
            params, state, min(n, k0 + chunk), reference, ts, _restored(sensor, cp), chunk, on_chunk, None,
            k_start=k0, k_contact=kc))

    div = divergence_of(run, params, ts, growth)
    kc = run.k_contact
    result = SimulationSummary(
        samples=run.n_done, final_force_load_n=first.final[0], final_force_load_hat_n=first.final[1],
        contact_index=kc, contact_time_s=kc * ts if kc >= 0 else math.nan,
        impact_force_n=run.impact_force if kc >= 0 else math.nan,
        impact_time_s=run.impact_k * ts if kc >= 0 and run.impact_k >= 0 else math.nan,
        divergence=div, plant=plant, environment=environment, loop=loop, ideal_velocity=bool(ideal_velocity),
        reference=reference, sensor=sensor, settings=settings, backend=run.backend, wall_time_s=wall,
        chunk_samples=chunk)
    poles = model.poles()
    reasons = _early_reasons(model, poles, div, kc, n)
    scale = reference.scale()
    if div is not None or not _judgeable(kc, n):
        report = _unjudged(reasons, model, poles, scale, tol, div)
    else:
        report = first.judgement.report(reasons, model, poles, scale, tol)
    if csv_path is not None:
        from rfob_cli.io.csvfiles import write_csv_blocks

        with_model = div is None and _judgeable(kc, n)  # the model column of a judged run only, as in memory
        write_csv_blocks(csv_path, list(CSV_COLUMNS), _csv_chunks(
            params, x0, n, reference, ts, sensor, chunk, model if with_model else None, kc, progress))
    return StreamedSimulation(result, report, None if csv_path is None else str(csv_path))


def _restored(sensor: Sensor, cp):
    if cp is None:
        return None
    src = _NoiseSource(sensor)
    src.restore(cp)
    return src


def _drive(params, state, n, reference, ts, noise, chunk, on_chunk, progress, *, k_start=0, k_contact=None):
    """One pass of the kernel over samples ``[k_start, n)`` in chunks; ``on_chunk(k0, outputs, info,
    state, noise)`` after each (``state`` the kernel's after the chunk)."""
    src = _ReferenceSource(reference, ts, n)
    box = {}

    def handed(k0, outputs, info):
        on_chunk(k0, outputs, info, box, noise)
        if progress is not None:
            progress(int(info[0]) - k0)

    run = simkernel.run_stream(params, state, n, src, noise, chunk, handed, k_start=k_start, k_contact=k_contact,
                               state_out=box)
    return run


class _FirstPass:
    """The aggregates of the first pass (the summary)."""

    _SIGNALS = tuple(_SIGNAL_TRACE.values())

    def __init__(self, n, ts, model, reference, tol, start) -> None:
        self.n, self.ts, self.model, self.reference, self.tol = n, ts, model, reference, tol
        self.final = (math.nan, math.nan)
        self.judgement = None
        # per chunk: (k0, contact sample before it (None: from the state), state and noise
        # checkpoint before it, the signals' largest finite magnitudes, their finite counts)
        self.chunks = []
        self._start = start

    def add(self, k0, o, info, box, noise) -> None:
        done = o["t"].size
        if done:
            self.final = (float(o["F_load"][-1]), float(o["F_load_hat"][-1]))
        start = self._start
        maxima, counts = {}, {}
        for sig in self._SIGNALS:
            a = np.abs(o[sig])
            fin = a[np.isfinite(a)]
            maxima[sig] = float(np.max(fin)) if fin.size else -math.inf
            counts[sig] = int(fin.size)
        self.chunks.append((k0, start[0], start[1], start[2], maxima, counts))
        kc = int(info[1])
        self._start = (kc, box["state"].copy(), None if noise is None else noise.checkpoint())
        if kc >= 0 and done:
            if self.judgement is None:
                self.judgement = _Judgement(self.model, self.reference, self.ts, self.n - kc, self.tol)
            a = max(kc - k0, 0)
            self.judgement.add(o["F_load_hat"][a:], o["F_load"][a:])

    def growth_rate(self, signal, run, rerun) -> float:
        """:func:`rfob_cli.simulation.run._growth_rate` of the signal's trace (plus the offending
        end-of-sample value for position and velocity), from the chunk maxima and one chunk run again."""
        sig = _SIGNAL_TRACE[signal]
        extra = signal in ("position", "velocity")
        bad = abs(run.bad_value)
        bad_finite = extra and math.isfinite(bad)
        count = sum(c[5][sig] for c in self.chunks) + (1 if bad_finite else 0)
        if count < 3:
            return math.nan
        top = max([c[4][sig] for c in self.chunks] + ([bad] if bad_finite else []))
        if not top > 0:
            return math.nan
        thr = top * 1e-6
        i0 = env0 = None
        for k0, kc, state, cp, maxima, _ in self.chunks:
            if maxima[sig] >= thr:
                found = {}

                def first(k, o, info, box, noise, found=found):
                    a = np.abs(o[sig])
                    hit = np.flatnonzero(np.isfinite(a) & (a >= thr))
                    if hit.size and "i" not in found:
                        found["i"], found["v"] = k + int(hit[0]), a[hit[0]]

                rerun(k0, kc, state, cp, first)
                i0, env0 = found["i"], found["v"]
                break
        if i0 is None:  # only the appended end-of-sample value reaches it
            i0, env0 = count - 1, np.float64(bad)
        t_last, t0 = np.float64(count - 1) * self.ts, np.float64(i0) * self.ts
        if t_last - t0 <= 0 or env0 <= 0:
            return math.nan
        with np.errstate(all="ignore"):
            return float(math.log(np.float64(top) / env0) / (t_last - t0))


def _csv_chunks(params, x0, n, reference, ts, sensor, chunk, model, kc, progress):
    """The second pass: the columns of each chunk, as ``SimulationResult.columns`` has them
    (the kernel resumed chunk by chunk from its state, the same calls as one pass)."""
    source = None if model is None else _ModelSource(model, reference, ts, n - kc)
    noise = _NoiseSource(sensor) if sensor.noise_std_m > 0 else None
    state, k, k_contact = x0, 0, None
    while k < n:
        got = {}

        def collect(k0, o, info, box, noise_):
            m = o["t"].size
            model_col = np.full(m, np.nan)
            phase = np.zeros(m)
            if kc >= 0 and k0 + m > kc:
                a = max(kc - k0, 0)
                phase[a:] = 1.0
                if source is not None:
                    model_col[a:] = source.take(m - a)[0]
            got["columns"] = [o[ch] for _, _, ch in TRACE_COLUMNS] + [model_col, phase]
            got["state"], got["kc"], got["done"] = box["state"].copy(), int(info[1]), int(info[0])
            got["diverged"] = bool(info[2])

        end = min(n, k + chunk)
        _drive(params, state, end, reference, ts, noise, chunk, collect, progress, k_start=k, k_contact=k_contact)
        yield got["columns"]
        if got["diverged"]:  # the run ends here
            return
        state, k, k_contact = got["state"], end, got["kc"]
