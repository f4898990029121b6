"""Identification of the plant and the environment, Sec. V, eqs. (40)-(47).

Two regressions, each solved by recursive least squares (RLS) with a
forgetting factor and a projection onto a box of plausible values:

* free motion, eq. (42): ``u_nc = rho_nc^T delta_nc`` with
  ``u_nc = K_Fn I`` (``= M_mn a_des + F_dis_hat``, the DOB's current
  command, Fig. 1), ``rho_nc = [x'', x', sigma(x'), 1]``,
  ``delta_nc = [M_m, k_vsc, k_clmb, F_d]``;
* contact, eq. (45): ``u_c = F_load_hat`` (the RFOB estimate computed with
  the identified plant), ``rho_c = [x', x, 1]``,
  ``delta_c = [D_env, K_env, F_d]``.

Units of the estimates
----------------------
Eq. (40) reads ``K_F (M_mn a_des + F_dis_hat)/K_Fn = M_m x'' + F_frc +
F_load``: the current is ``I = u_nc / K_Fn`` and the motor force is
``K_F I``.  With ``u = K_Fn I`` the regression therefore identifies
``(K_Fn/K_F) [M_m, k_vsc, k_clmb, F_d]`` and, through ``F_load_hat``,
``(K_Fn/K_F) [D_env, K_env, F_d]``: every estimate is *in units of the
nominal thrust coefficient*.  They equal the physical values when
``K_Fn = K_F`` (the paper: "thrust coefficient can be identified
precisely"); otherwise multiply by ``K_F/K_Fn``.  The design needs no
conversion: ``M_mn = alpha M_m K_Fn/K_F`` (eq. (1)) is ``alpha`` times the
identified mass, and the design depends on the environment only through
``D/M`` and ``K/M``, which the common factor leaves unchanged.

Signals and filters
-------------------
Rows follow the log's sample times ``t_k = t_0 + k Ts``.

* Acceleration and velocity: central differences of the logged position,
  ``x''_k = (x_{k+1} - 2 x_k + x_{k-1})/Ts^2`` and
  ``x'_k = (x_{k+1} - x_{k-1})/(2 Ts)``; both refer to ``t_k`` with an error
  ``O((omega Ts)^2)``.
* Input: with ``current_hold="zoh"`` (a sampled controller's log, the
  convention of :mod:`rfob_cli.simulation.run`: ``I_k`` is held from ``t_k`` to
  ``t_{k+1}``) ``u_k = K_Fn (I_{k-1} + I_k)/2``: for a piecewise-constant
  force the central second difference is *exactly* the mean of the
  accelerations of the two intervals around ``t_k``, so this pairing has no
  half-sample lag.  ``current_hold="sampled"`` (a continuous current sampled
  at ``t_k``) uses ``u_k = K_Fn I_k``.
* Coulomb regressor: ``sigma(x') = tanh(x'_w / v_s)`` (the smooth sign of
  eq. (41), [22]; ``v_s`` = ``coulomb_smoothing_m_per_s``) with ``x'_w``
  the Savitzky-Golay derivative of degree ``coulomb_velocity_order``
  (default 5) over ``+-m`` samples (``2 m Ts`` =
  ``coulomb_velocity_window_s``, default 2 ms, widened for a noisy log:
  "Coulomb friction under noise" below;
  :func:`~rfob_cli.identification.regressors.savgol_derivative_weights`): centred, hence without lag, far less
  noisy than ``x'_k`` and flat to ``O((omega m Ts)^6)``.  Near a velocity
  reversal the smooth sign is as sensitive to a velocity error as
  ``1/v_s``, so both matter: position noise (0.1 um rms on the reference
  log: k_vsc off by 2.8 % with the plain central difference, 0.07 % with
  the default) and a non-flat response, which shifts the zero crossings of
  a multi-frequency motion (a plain difference over 1 ms: D_env -0.7 %
  noise-free; the default: < 0.01 %).
* All channels -- ``u``, ``x''``, ``x'``, ``sigma``, ``x`` and the constant
  regressor ``1`` -- then pass through the *same* causal
  low-pass ``F(s) = (lambda/(s + lambda))^n`` (``lambda`` =
  ``filter_cutoff_rad_s``, ``n`` = ``filter_order``; each section
  discretised as ``y_k = e y_{k-1} + (1 - e) x_k``, ``e = exp(-lambda
  Ts)``), started at rest at the beginning of every segment (a start at
  steady state on the first sample would carry that sample's noise, e.g.
  ``q/Ts^2`` of quantisation in ``x''``, through the whole transient).
  Because the filter is linear and identical on
  both sides (and so are its initial states), eqs. (42) and (45) hold
  exactly for the filtered signals: filtering removes the noise that
  differentiation amplifies without the bias that filtering only the
  regressors (or only the output) would cause.  With position noise of
  standard deviation ``s_x`` the filtered acceleration has noise standard
  deviation ``sqrt(3/16 Ts lambda^5) s_x`` for ``n = 3`` (``n >= 3`` keeps
  ``s^2 F(s)`` strictly proper).
* Filter warm-up: the start at rest has a price on a noisy log.  The
  differenced channels of the first samples of a segment carry their
  noise (``x''`` ~ ``s_x/Ts^2``) without the neighbours that cancel it in
  steady state, so each segment's filtered regressors begin with a
  transient of that noise, decaying as ``(lambda t)^(n-1) e^(-lambda t)``
  -- about 1 N on the 0.5 kg issue-11 log at 1 um, against a steady
  filtered noise of 1 mN; with the initial-covariance prior of RLS and a
  forgetting memory of 1 s it moved M by up to -18 % and D_env by up to
  -37 % (seed-dependent).  The filter therefore runs over the first
  ``FILTER_WARMUP (n + 1)/lambda`` (3 x 4/200 = 60 ms) of every segment
  without the regression using those rows (at most half of a short
  segment; :attr:`IdentificationResult.filter_warmup_s`): eqs. (42) and
  (45) still hold exactly for the rows used.  A noise-free log (position
  noise below :data:`NOISE_FLOOR_M`, 0.1 nm) has no such transient and
  no warm-up.
* The contact output is the RFOB estimate formed with the identification
  filter in place of the RFOB's own low-pass: ``u_c = F[u] - F[rho_nc]^T
  delta_nc`` with the final free-motion estimate (off-line: the same plant
  for every contact sample).  It equals ``F[F_load]`` exactly when the
  plant is identified exactly.  The RFOB as implemented (Fig. 3, cut-offs
  ``g_RFOB`` and ``g_v``) is computed separately (:func:`rfob_estimate`) to
  report its accuracy against a force sensor; regressing *its* output on
  unfiltered ``[x', x, 1]`` would bias ``D`` and ``K`` by the phase lag of
  ``g_RFOB/(s + g_RFOB)`` at the contact frequencies.

Phases
------
``contact_after_s`` when given (contact from that time on); else the
``phase`` column when present; else contact where ``|force|`` (force
column) or ``|F_load_hat|`` (RFOB with the nominal plant, then -- second
pass -- with the plant identified on the first pass's free samples) exceeds
``contact_threshold_n`` (default: see :func:`detect_contact`); runs shorter
than ``min_phase_s`` are merged into their neighbours.  A detected split
must be clear, or it is a DataError that suggests a phase column or
``--contact-after``: each phase at least :data:`MIN_PHASE_SAMPLES` samples,
and the contact level (5th percentile of ``|signal|`` over contact) at
least :data:`PHASE_SEPARATION` times the free level (99th percentile over
free).  The rule, its numbers and the runs found are in
:attr:`IdentificationResult.phase_rule` and ``phase_runs``.  Samples within
``transition_guard_s`` of each change of phase, on both sides (impact
transients, Sec. V, Fig. 12a; a detector that lags -- the RFOB by about
``1/g_RFOB`` -- would otherwise hand contact samples to the end of the free
phase, where the forgetting-weighted final estimate is most sensitive), the
first and the last sample are used by neither regression.
Each phase's RLS runs over its own samples only, in time order; its
estimate is held while the other phase runs.

Projection, eqs. (44) and (47)
------------------------------
Read literally, ``Prj{.}(i) = 0`` whenever the *current* estimate
``delta(i)`` is at or beyond a bound.  That reading (``projection=
"literal"``, offered for comparison) has two defects: an update from inside
the box may overshoot a bound (nothing stops it), and a component that is at
or beyond a bound is frozen *for ever*, whatever the direction of later
updates -- an estimate that starts on a bound (e.g. friction 0 with lower
bound 0) is never updated, one that overshoots stays outside the box.

The sound reading, used here, applies the condition to the *updated* value: the
increment of component ``i`` is set to 0 when ``delta(t-1)(i) + K(i) e``
would leave ``[min(i), max(i)]`` ("freeze only the updates that push out";
an update back inside is accepted, so nothing sticks to a bound).  Two
variants:

* ``projection="freeze"``: eqs. (43)-(44) exactly as printed otherwise --
  the other components keep their increments ``K e``.  These were computed
  as if the frozen component had moved, so the estimate is left
  inconsistent with the data by an amount that decays only with the
  forgetting memory; after wild first updates this biases the result, by
  an amount that depends on the data and on ``Gamma(0)`` (simulated test
  log, 1 s of contact, ``initial_covariance = 100``: D_env +13 %, with
  "clip" too; "conditional": -0.1 %).
* ``projection="conditional"`` (default): freeze as above and re-solve the other
  components given the frozen ones, ``delta_F = cand_F - R_FF^{-1} R_FA
  (delta_A - cand_A)`` with ``R = Gamma(t)^{-1}`` -- the least-squares
  update conditioned on the frozen components (projection onto
  ``delta_A = delta_A(t-1)`` in the metric of ``Gamma(t)^{-1}``),
  repeated while a re-solved component leaves the box.  The inconsistency
  left behind then lies only along the frozen components' own information
  and is negligible once they are well determined.

``projection="clip"`` is the standard (Euclidean) projection onto the box,
``delta(t) = clip(delta(t-1) + K e)``: the estimate moves *onto* the bound
instead of staying at its previous value; like "freeze" it leaves the other
components' increments unchanged.  ``projection="none"`` is plain RLS.
Every variant but "literal" keeps every estimate inside the box.  As in
eqs. (43), (46) the gain and the covariance are updated regardless of the
projection.

Fast exact recursion
--------------------
Without projection events, RLS with forgetting factor ``mu`` is exactly
the information-form recursion ``R_t = mu R_{t-1} + rho rho^T``,
``b_t = mu b_{t-1} + rho u``, ``delta_t = R_t^{-1} b_t`` (with ``R_{-1} =
Gamma_0^{-1}``, ``b_{-1} = R_{-1} delta_0``); a projection at ``s`` changes
``b_s`` to ``R_s delta_s`` and the difference decays as ``mu^(t-s)``.  The
sums are first-order recursive filters evaluated with numpy in blocks
(:func:`recursive_filter`), the small systems are solved batched
(:func:`_spd_inverse`), candidate estimates are computed block-wise after
the last event, and stretches of dense projection events are stepped
sequentially with eq. (43) itself.  The result equals the sequential
recursion (43)/(44) to rounding (``tests/test_identification.py``).

The C kernel runs this very evaluation one sample at a time
(:func:`rfob_cli.simulation.kernel.rls_rows`; the identification filter
too, :func:`~rfob_cli.simulation.kernel.lowpass_block_rows`): the block
sums with the weights of :func:`rfob_cli.numerics.filters.block_plan`, the
same Cholesky operations, the small products summed in one fixed order
(:func:`_times`, :func:`_matvec`, :func:`_info_theta`; no BLAS/LAPACK, whose
rounding depends on the machine) and the Python-float projection -- so both
give the same numbers bit for bit (``tests/test_identify.py``), the C one in
one pass holding ``O(p^2)`` state (a 2e6-row log: about 0.3 s instead of
10 s, no ``(10, n)`` arrays).  numpy is the fallback when the kernel is not
compiled.
Internally the regressors are centred and scaled (``Gamma_0`` =
``initial_covariance`` times the identity in those normalised coordinates),
which changes nothing in exact arithmetic but keeps ``R_t`` well conditioned.

Accuracy
--------
Tested (``tests/test_identification.py``) on the reference closed-form log
(Table I plant with ``k_vsc = 0.5 N s/m``, ``k_clmb = 0.05 N``, ``F_d =
0.1 N``; 2 s of multisine free motion, 2 s of multisine contact with
``K_env = 6500 N/m``, ``D_env = 2 N s/m``; ``Ts = 0.1 ms``; default
options): noise-free, every estimate within 0.01 % of the truth; with
0.1 um rms position noise and 0.1 um quantisation, within 0.5 % and within
4 reported standard errors (10 seeds; observed worst 0.21 % for D_env,
3.1 se); with 1 um and 1 um, within 5 % and 4 standard errors (observed
worst 1.0 % for D_env, 2.9 se).  On a log of :mod:`rfob_cli.simulation.run` (N = 100 sub-steps)
within 0.2 %, the remainder being the simulator's integration error (with
its default N = 10 the semi-implicit Euler shifts the apparent damping by
about ``K h/2``: D_env -1.5 %).

Coulomb friction under noise
----------------------------
In contact the velocity stays near ``v_s``, where ``sigma = tanh(x'/v_s)``
is steep, and the Coulomb slope ``k_clmb/v_s`` dwarfs the damping (40
times D_env on the 0.5 kg / 0.8 N / 20 N s/m / 2e4 N/m log of issue 11):
any error in the mean of ``sigma`` there correlates with the velocity and
is taken for damping (1 um of noise, the former 2 ms cubic window: D_env
+130 to +150 %, "converged").  The friction is carried from free motion
into contact (``u_c`` above, with its uncertainty: "Convergence and
uncertainty"); what must be right is ``sigma`` itself.  Three measures,
all on by default:

* The window from the noise (``coulomb_window_from_noise``): the position
  noise ``s_x`` is estimated from the log
  (:func:`~rfob_cli.identification.regressors.position_noise_std`, fourth
  differences) and the Savitzky-Golay window widened, from
  ``coulomb_velocity_window_s``, until the noise of the velocity inside
  ``sigma`` is at most ``SIGMA_NOISE_RATIO = 0.15`` of ``v_s``
  (:func:`~rfob_cli.identification.regressors.noise_half_width`; 1 um:
  about 10 ms with degree 5).  Degree 5 (``coulomb_velocity_order``): a
  wider window distorts contact motion of tens of Hz, the quintic far less
  than the cubic (the reference log at 1 um, 83 Hz in contact: D_env
  -11 % with the cubic at 0.06 ``v_s``, -0.6 % now).
* Errors in variables (``coulomb_noise_correction``): the noise left in
  the velocity, ``r = s_v/v_s`` (:attr:`IdentificationResult.coulomb_velocity_noise_ratio`,
  from ``s_x`` and the window's weights), lowers the mean slope of
  ``sigma`` near 0 by ``~r^2``; ``sigma`` is replaced by the corrected
  score ``tanh + r^2 t s + r^4 t s (3 s - 1)``
  (:func:`~rfob_cli.identification.regressors.corrected_sigma`), whose mean
  over Gaussian noise is ``tanh`` of the true velocity to ``O(r^6)``.
  The velocity noise is a sum over the window of many noise samples, so
  Gaussian to a good approximation, also for dithered quantisation.
* A staircase is not noise: a position on a lattice (encoder counts;
  :func:`~rfob_cli.identification.regressors.quantisation_step`,
  :attr:`IdentificationResult.position_quantum_m`) with less noise than
  half a quantum ``q`` has a deterministic error, which the correction
  would not describe; the window is then chosen for a noise of ``q``
  (1 um: about 10 ms) and ``sigma`` is not corrected.
* Noise added *after* the quantiser, ``Q(x) + e`` (a sensor whose
  electronics add noise to its counts; the simulation's model until its
  kernel version 5), takes the log off the
  lattice's steps but not its staircase: the fourth differences then mix
  the two (0.1 um of noise on a 1 um lattice reads as 0.25 um), and a
  window and a correction for *white* noise of that size are both wrong --
  the staircase's velocity error is a ripple at ``|x'|/q`` correlated with
  the motion, which a window sized for 0.25 um passes near reversals, and
  the white part is 0.1 um (k_vsc -12 % to -77 %, D_env +8 %, "converged").
  The lattice is therefore also sought in the positions themselves
  (:func:`~rfob_cli.identification.regressors.noisy_lattice`): the
  path-weighted characteristic function of the positions at ``1/q`` is
  ``exp(-2 pi^2 s^2/q^2)`` for Gaussian noise ``s`` about the lattice,
  whatever the motion, against a background of ``~1/sqrt(n)`` off it;
  found (6 times the background, consistent with the fourth differences),
  the window is chosen for a noise of ``q`` and ``sigma`` corrected for
  ``s`` only (:attr:`IdentificationResult.position_noise_m` is then ``s``).
  The limit is statistical: beyond ``s ~ 0.4 q`` (43000 samples; about
  ``0.5 q`` for 2e6) the lattice is invisible and the log is taken for a
  noisy one (below).

Measured on closed-loop logs of :mod:`rfob_cli.simulation.run` (DOB position
control in free motion, then force control in contact; 0.5 kg / 20 N s/m /
2e4 N/m, the same with a fast contact, 2 kg / 50 N s/m / 5e4 N/m, the Table I
plant / 2 N s/m / 6500 N/m; Coulomb 0, 0.05, 0.8, 1 N; noise 0, 0.1, 1 um;
lattice 0, 1 um; 2 seeds, 168 logs): worst M -0.25 %, K_env -0.12 %, D_env
+2.95 %, k_vsc -1.44 %, k_clmb +0.45 %
(``tests/test_identification.py::test_closed_loop_logs_with_coulomb_friction``).
Off target: the Table I plant with 0.8-1 N of Coulomb friction
(``k_clmb/v_s`` 400-500 times D_env) at 1 um of noise or a 1 um lattice,
D_env +64 to +83 % at 6-10 standard errors: ``sigma``
of the simulator's true velocity gives D_env within 0.5 %, of that velocity
smoothed by the 10 ms window the noise requires +69 to +81 % -- the true
velocity has features near reversals shorter than the window (jitter driven
by the noise through the loop and the friction's own kinks, 0.2-0.3 ``v_s``
rms), a resolution limit of a velocity estimated from the position alone
(noise-free or at 0.1 um: within 2 %; a Gaussian-smoothing model of that
jitter from the current was tried and changed D_env by 1-2 % only).  Such
a contact estimate is not reported as converged: when the window was
widened for noise, the contact regression runs again with it
``WINDOW_CHECK_FACTOR`` = 1.5 times wider, and a parameter that moves by
more than 3 standard errors and 10 % of its value (the offset: of the
larger of its value and its scale) depends on the velocity resolution of
``sigma`` -- a warning names both windows and values, and it is not
converged.  On the grid above: the largest such move of D_env is 1.7 %
(K_env 0.07 %) where the estimates are within target, at least 104 % in
the Table I corner, which is flagged on every log.  (The free-motion
estimates are not checked so; on the 24 logs of the next paragraph their
largest move with the wider window is 0.7 % (1 standard error), 2.3 % in
the Table I corner.)

Noise added after a 1 um quantiser (``tests/test_identification.py::
test_closed_loop_logs_with_noise_added_after_the_quantiser``; the four
plants, Coulomb 0.05 and 1 N, noise 0.1, 0.3 and 1 um, 24 logs): worst M
-0.31 %, k_vsc -1.14 %, k_clmb +0.47 %, D_env +2.64 %, K_env -0.11 %, but
for the Table I corner with 1 N (D_env +80 to +82 %, flagged as above;
there k_vsc -2.4 %).  Not resolved: noise of 0.42 to about 1 quantum
after the quantiser, where the lattice is lost in the background of a
43000-row log but its staircase still biases the window chosen for the
noise -- 1 N of Coulomb friction on the issue-11 plant, reported
converged: D_env +5.5 to +8.1 % at 0.42-0.7 um (2 seeds), +3.5 to +7.2 %
at 1 um (5 seeds; +1.1 to +5.1 % with the same noise before the
quantiser, whose standard error is 2.2-3.6 %); k_vsc -4 to -20 % on Table I
with 1 N at 0.42-0.7 um, whose D_env is flagged.  A survey of 960 logs
(the four plants; Coulomb 0, 0.05, 0.8, 1 N; noise 0.1, 0.3, 0.5, 0.7, 1 um
before a 1 um quantiser, after it, and without one; seeds 0-3) found 14
estimates outside the target and reported converged: 7 are this corner
(D_env +5.0 to +9.9 % at 0.5 um, +5.6 to +7.3 % at 0.7 um, +6.2 % at 1 um;
there the window check moves D_env by 0-2.7 standard errors and 0-6 %, so
no threshold of it separates these from the logs within target, whose
largest move is 3.1 standard errors), and 7 are k_vsc of the Table I
plant with 0.8-1 N (-13.6 to +10.4 %, against the 10 % target), within
2.13 of their standard errors of 2.4-6.9 %: over the 96 logs of that
corner (0.3-1 um, the three sensor models) k_vsc's 95 % intervals cover
the truth in 98 % (RMS of error/standard error 0.92) -- noise the
standard error states, not a bias.  No sensor logs that (an
encoder's noise comes before its quantiser: a lattice found exactly);
the simulation's sensor model does
(``test_noise_of_half_a_quantum_after_the_quantiser_is_not_resolved``).

Excluding the rows near reversals was tried and rejected: the filter,
restarted at rest on every short stretch, builds the signal up but not the
differentiation noise, and the errors-in-variables attenuation that
follows biased M by -50 % (even with the true velocity choosing the rows).

Convergence and uncertainty
---------------------------
"The parameters should be updated when they converge" (Sec. V).  A
parameter's tolerance band is ``rtol * max(|delta_final|, scale)`` with
``scale = RMS(u)/RMS(rho_i)`` (the change of the parameter that moves the
predicted force by ``rtol`` of its RMS; it matters for parameters near 0)
and ``rtol = convergence_rtol``.  Its convergence time is the first sample
time after which the estimate stays inside the band around its final value
until the phase ends; it is *converged* (trustworthy) when it has stayed
there for at least ``convergence_hold_s`` and its standard error is below
``max(|value|, scale)`` -- otherwise the data do not determine it, and it
is reported as such (a warning), not as converged.

The uncertainty is the standard error of the final estimate of the
forgetting-weighted least-squares problem, a sandwich that allows for the
coloured residuals (the identification filter correlates them over
``~n/lambda``, the window of ``sigma`` too): ``Cov = P S P``, ``P =
R^{-1}``, ``S`` the long-run covariance of the scores ``g_k = mu^(n-1-k)
rho_k e_k`` (``e`` the residuals at the final estimate), estimated
(heteroscedasticity and autocorrelation consistent, Newey-West type) as
``sum_l k(l/L) Gamma_l`` with the Parzen lag window ``k`` (positive
semi-definite) and the bandwidth ``L = HAC_BANDWIDTH = 4`` times the first
zero crossing of the residuals' autocorrelation (a few hundred samples);
``L`` 1 or 16 times that covered worse.  Degrees of freedom corrected
(``n_eff/(n_eff - p)``).  The contact estimate depends on the free-motion
plant through ``u_c``; that plant's covariance is carried over, ``Cov_c +=
J Cov_nc J^T`` with ``J = -P_c sum mu^(n-1-k) rho_c rho_nc^T``.  Coverage
of the 95 % intervals (``tests/test_identification.py``, every parameter):
0.89-0.96 on the reference log at 0.1 um (100 seeds), 0.90-0.96 on the
closed-loop issue-11 log at 1 um (50 seeds).

A staircase is not such noise.  On a lattice with less noise than half a
quantum (``position_quantum_m`` found, the noise below ``q/2``) the
position's error is a deterministic function of the motion, coloured far
beyond the residuals' zero crossings and entering the regressors
themselves (errors in variables): the sandwich alone covered k_vsc and
k_clmb of the closed-loop issue-11 plant in 62-80 % of the logs at 0, 0.1
and 0.3 um before a 1 um quantiser.  The staircase is therefore
propagated (:func:`_requantised_covariance`): the motion, smoothed off
the lattice (Savitzky-Golay over the window of ``sigma``), is quantised
again at ``REQUANTISE_COPIES = 8`` offsets ``(b + 1/2) q/8`` of the
lattice, and each copy's staircase changes the phase's estimate, to first
order in the regressors' filtered channels and exactly through ``tanh``,
by ``-P sum_k w_k rho_k F[a . d channels]_k`` over the last
``REQUANTISE_MEMORIES/(1 - mu)`` rows (2 forgetting memories; O(1/(1 -
mu)), whatever the log's length); the mean of their outer products is the
staircase's covariance, with its colour through the differences, the
window and the filter, and its bias from the offset included.  It and the
sandwich are two estimates of the same position error (the sandwich sees
only the residuals, which on a staircase both over- and under-state it;
the copies do not see noise in the current or under the quantiser):
the covariance is the larger of the two in every direction
(:func:`_covariance_union`).  With a window widened for the quantum the
window check's change of the contact estimate is a bias, not noise
(deterministic input): its outer product is added (Table I: K_env
-0.013 %, 4-5 standard errors, from the 10 ms window, would otherwise
never be covered).  Coverage over 50 logs per case (seeded noise and a
sub-quantum offset of the wall: the staircase itself changes;
``test_standard_errors_cover_the_truth_on_staircase_logs``): issue-11 plant
0.88-1.00, Table I 0.90-1.00 for every parameter.  The intervals are not
too narrow, but many are too wide, and the upper end of issue 11's 85-99 %
is not met (``test_standard_errors_on_staircase_logs_are_not_too_wide``, an
expected failure in 5 of the 6 cases): the median standard error over the
actual RMS error is 0.8-1.9 for most parameters, 2.5-3.9 for k_vsc and
k_clmb of Table I at 0 and 0.1 um, F_d of Table I at 0 (4.2) and K_env
and the offset of the issue-11 plant at 0 (2.7, 3.8; the offset 2.5 at 0.1
um), and 5.5-10 for D_env of Table I.  The causes, measured on those logs:

* Table I D_env: the window check's outer product.  Its change of D_env
  (+0.67 % with 1.5 times the window) is ten times the actual error, while
  the same term for K_env is 0.83 of the bias it has to cover; the change
  is no power of the window (+0.29, +0.67, +0.87, -2.7 % at 1.25, 1.5, 2
  and 3 times it), so no extrapolation gives the chosen window's own bias.
  The sandwich there is 2.4 times the actual error too (0 and 0.1 um): at
  0 the part of the contact residual common to every log (a deterministic
  mismatch, a bias the sandwich counts as noise) holds 97 % of its RMS;
  without it, 0.86.
* Table I k_vsc and k_clmb at 0 and 0.1 um, F_d at 0: both estimates are
  too wide (the sandwich 2.2-4.1 times, the copies 2.2-2.7 times for k_vsc
  and k_clmb).  Without noise the staircase's error is one function of
  one random number, the lattice's offset, not a stationary process of the
  sandwich's kind; the copies' smoothed motion keeps ripple of the lattice
  (copies of the simulator's true motion spread 0.62 times as much), and
  in closed loop the motion follows its own lattice (the 50 logs' k_vsc
  spreads 0.43 times as much as one simulated motion re-quantised at 50
  offsets).
* The issue-11 plant's K_env at 0 and its offset at 0 and 0.1 um: the
  sandwich 2.6 and 1.9-3.1, the offset's copies 1.9-2.7 times.

Tried and rejected: each standard error the larger of the two marginals
instead of :func:`_covariance_union` (issue-11 k_clmb covered 0.84 at 0),
a HAC bandwidth of 16 or 64 zero crossings on a staircase log (M covered
0.86 and 0.80 at the worst, its standard error up to 1.35 and 1.6 times
too small; Table I k_vsc still 3.7-4.0 times too wide), the motion
smoothed over 2 or 3 windows for the copies (their Table I k_vsc 2.5 and
2.2 times, the union's unchanged).  A log with noise of half a quantum
or more is dithered: the sandwich alone.

The standard error describes
the random error from noise, not a bias from an unmodelled effect (the
simulator's own integration error, e.g. D_env -1.5 % with its default 10
sub-steps on the Table I contact, is many standard errors at 0.1 um).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import field
from typing import TYPE_CHECKING

import numpy as np

from rfob_cli.errors import DataError, UndeterminedError
from rfob_cli.identification.logs import MotionLog
from rfob_cli.loop.model import TABLE_I
from rfob_cli.identification.regressors import (CHANNELS, MAX_SIGMA_WINDOW_S, _savgol_row, channels,
                                                corrected_sigma, noise_half_width, noisy_lattice,
                                                position_noise_std, quantisation_step, savgol_smooth,
                                                savgol_velocity, sigma_channel, sigma_half_width,
                                                velocity_noise_std)
from rfob_cli.numerics.filters import recursive_filter_last
from rfob_cli.loop.validation import ParameterError, in_range, positive
from rfob_cli.records import frozen

if TYPE_CHECKING:  # the design module is imported lazily (start-up time)
    from rfob_cli.synthesis.rules import DesignInputs

__all__ = [
    "IdentificationOptions",
    "ParameterEstimate",
    "PhaseIdentification",
    "IdentificationResult",
    "RlsRun",
    "identify",
    "recursive_least_squares",
    "rfob_estimate",
    "detect_contact",
    "convergence_times",
    "PROJECTIONS",
    "FREE_PARAMETERS",
    "CONTACT_PARAMETERS",
    "MIN_PHASE_SAMPLES",
    "MAX_CONDITION",
    "FORGETTING_MIN",
    "SINGULAR_PIVOT",
    "PHASE_SEPARATION",
]

#: Projection variants (module docstring, "Projection").
PROJECTIONS = ("conditional", "freeze", "clip", "none", "literal")

#: (name, symbol, unit) of ``delta_nc``, eq. (42).
FREE_PARAMETERS = (
    ("mass", "M_m", "kg"),
    ("viscous_friction", "k_vsc", "N s/m"),
    ("coulomb_friction", "k_clmb", "N"),
    ("disturbance", "F_d", "N"),
)
#: (name, symbol, unit) of ``delta_c``, eq. (45).
CONTACT_PARAMETERS = (
    ("damping", "D_env", "N s/m"),
    ("stiffness", "K_env", "N/m"),
    ("offset", "F_d", "N"),
)

#: Fewest usable samples of a phase that is identified.
MIN_PHASE_SAMPLES = 100
#: Largest condition number of a phase's normalised information matrix
#: (regressors centred, unit RMS); beyond it the phase has no excitation.
MAX_CONDITION = 1e12
#: Smallest admissible forgetting factor, 0.98: a forgetting memory
#: ``1/(1 - mu)`` of at least 50 samples, i.e. a window of ``(1 + mu)/(1 -
#: mu) = 99`` effective samples (the weighted count of
#: :func:`_standard_errors`), about the :data:`MIN_PHASE_SAMPLES` a phase
#: needs.  A shorter memory leaves the 3-4 parameters to a few filtered,
#: hence strongly correlated, samples: ``R_t`` becomes singular to working
#: precision (mu = 0.1 gave NaN for every estimate) and the estimates are
#: noise (mu = 0.5: standard errors 1e6 times the values).
FORGETTING_MIN = 0.98
#: Relative Cholesky pivot (``~1/cond``) of the normalised information
#: matrix below which an estimate is not determined (:class:`RlsRun`).
SINGULAR_PIVOT = 1.0 / MAX_CONDITION
#: Filter warm-up, in time constants ``1/lambda`` per section plus one
#: (module docstring, "Signals and filters").
FILTER_WARMUP = 3.0
#: Position noise [m] below which a log counts as noise-free (no filter
#: warm-up).
NOISE_FLOOR_M = 1e-10
_QUIET = 24  # event-free sequential steps before returning to block mode


# --------------------------------------------------------------------------
# options


def _bounds(name: str, value, unit: str):
    if value is None:
        return None
    try:
        lo, hi = value
    except (TypeError, ValueError):
        raise ParameterError(name, f"expected a pair (lower, upper), got {value!r}") from None
    lo = float(lo)
    hi = float(hi)
    if math.isnan(lo) or math.isnan(hi) or not lo < hi:
        raise ParameterError(name, f"must satisfy lower < upper{' [' + unit + ']' if unit else ''}, "
                             f"got ({lo:g}, {hi:g})")
    return (lo, hi)


@frozen
class IdentificationOptions:
    """Options of :func:`identify` (SI units), validated on construction.

    Attributes
    ----------
    thrust_n_per_a : float
        Nominal thrust coefficient ``K_Fn`` [N/A] (Table I: 0.5); ``u = K_Fn I``.
    nominal_mass_kg : float
        ``M_mn`` [kg]: initial mass estimate, the RFOB's mass before
        identification, the scale of the default bounds (Table I: 0.025).
    gv_rad_s : float
        Velocity-filter cut-off ``g_v`` [rad/s] of the RFOB (Table II: 1000);
        also passed to the implied design.
    g_rfob_rad_s : float
        RFOB cut-off ``g_RFOB`` [rad/s] of the reported RFOB estimate (500, as
        Sec. VI-B).
    forgetting_free, forgetting_contact : float
        ``mu_nc``, ``mu_c`` of eqs. (43), (46), in ``[FORGETTING_MIN, 1]``
        = [0.98, 1] (:data:`FORGETTING_MIN`: a memory of at least 50
        samples); memory ``Ts/(1 - mu)`` (0.9999: 1 s at Ts = 0.1 ms).
    projection : str
        ``"conditional"`` (default), ``"freeze"``, ``"clip"``, ``"none"`` or
        ``"literal"`` (module docstring, "Projection").
    mass_bounds_kg, viscous_bounds_n_s_per_m, coulomb_bounds_n, disturbance_bounds_n :
        Bounds ``(lower, upper)`` of ``delta_nc``; None: ``[0.1, 10] M_mn``,
        ``[0, 10 M_mn g_v]``, ``[0, F_max]``, ``[-F_max, F_max]`` with
        ``F_max = K_Fn max|I|`` (largest motor force in the log).
    damping_bounds_n_s_per_m, stiffness_bounds_n_per_m, offset_bounds_n :
        Bounds of ``delta_c``; None: ``[0, 10 M_mn g_v]``,
        ``[0, 100 M_mn g_v^2]``, ``+-(F_max + D_max max|x'| + K_max max|x|)``.
    initial_free, initial_contact : tuple of float or None
        ``delta_nc(0)``, ``delta_c(0)``; None: ``(M_mn, 0, 0, 0)``,
        ``(0, 0, 0)`` (clipped into the bounds).
    initial_covariance : float
        ``Gamma(0)`` in normalised coordinates (module docstring), > 0.
    filter_cutoff_rad_s : float
        ``lambda`` of the identification filter [rad/s] (default 200).
    filter_order : int
        ``n`` of the identification filter, 1..6 (default 3).
    coulomb_smoothing_m_per_s : float
        ``v_s`` of ``sigma(v) = tanh(v/v_s)`` [m/s] (1e-3, as the simulation).
    coulomb_velocity_window_s : float or None
        Span ``2 m Ts`` of the Savitzky-Golay derivative inside ``sigma`` [s]
        (2 ms); None: ``2 Ts`` (``m = 1``, the plain central difference).
    coulomb_window_from_noise : bool
        Widen that window until the velocity noise inside ``sigma`` is at
        most ``SIGMA_NOISE_RATIO`` (0.15) of ``v_s``, for the position noise
        estimated from the log (module docstring, "Coulomb friction under
        noise"); default True (a noise-free log keeps the window above).
    coulomb_velocity_order : int
        Degree of the Savitzky-Golay fit of that velocity: 3, 5 (default) or
        7 (flatter in the pass band, noisier for the same window).
    coulomb_noise_correction : bool
        Correct ``sigma`` for the velocity noise inside it (errors in
        variables, :func:`~rfob_cli.identification.regressors.corrected_sigma`;
        module docstring, "Coulomb friction under noise"); default True.
    current_hold : str
        ``"zoh"`` (default) or ``"sampled"`` (module docstring).
    contact_threshold_n : float or None
        Contact detection threshold [N] (no phase column); None: automatic.
    min_phase_s : float
        Shortest detected phase [s]; shorter runs are merged (10 ms).
    transition_guard_s : float
        Samples excluded after each phase change [s] (5 ms).
    convergence_rtol : float
        Relative tolerance band of the convergence test (0.01).
    convergence_hold_s : float
        Time an estimate must stay in its band to count as converged (0.1 s).
    alpha : float
        ``alpha`` of the implied design (:class:`rfob_cli.synthesis.rules.DesignInputs`).
    contact_after_s : float or None
        Contact from this log time on, free motion before [s]; overrides a
        phase column and the detection (beyond the log's end: free only).
    thrust_calibrated : bool
        ``thrust_n_per_a`` is the motor's measured ``K_F`` (``K_Fn = K_F``):
        the estimates are physical values; False (default): they are in
        units of ``K_Fn`` (module docstring, "Units of the estimates"),
        and :attr:`IdentificationResult.units` says so.
    """

    thrust_n_per_a: float = TABLE_I.thrust_n_per_a
    nominal_mass_kg: float = TABLE_I.mass_kg
    gv_rad_s: float = TABLE_I.g_v_rad_s
    g_rfob_rad_s: float = 500.0
    forgetting_free: float = 0.9999
    forgetting_contact: float = 0.9999
    projection: str = "conditional"
    mass_bounds_kg: tuple[float, float] | None = None
    viscous_bounds_n_s_per_m: tuple[float, float] | None = None
    coulomb_bounds_n: tuple[float, float] | None = None
    disturbance_bounds_n: tuple[float, float] | None = None
    damping_bounds_n_s_per_m: tuple[float, float] | None = None
    stiffness_bounds_n_per_m: tuple[float, float] | None = None
    offset_bounds_n: tuple[float, float] | None = None
    initial_free: tuple[float, ...] | None = None
    initial_contact: tuple[float, ...] | None = None
    initial_covariance: float = 1e6
    filter_cutoff_rad_s: float = 200.0
    filter_order: int = 3
    coulomb_smoothing_m_per_s: float = 1e-3
    coulomb_velocity_window_s: float | None = 2e-3
    coulomb_window_from_noise: bool = True
    coulomb_velocity_order: int = 5
    coulomb_noise_correction: bool = True
    current_hold: str = "zoh"
    contact_threshold_n: float | None = None
    min_phase_s: float = 0.01
    transition_guard_s: float = 0.005
    convergence_rtol: float = 0.01
    convergence_hold_s: float = 0.1
    alpha: float = 1.0
    thrust_calibrated: bool = False
    contact_after_s: float | None = None

    def __post_init__(self) -> None:
        positive("thrust", self.thrust_n_per_a, "N/A")
        positive("nominal_mass", self.nominal_mass_kg, "kg")
        positive("gv", self.gv_rad_s, "rad/s")
        positive("g_rfob", self.g_rfob_rad_s, "rad/s")
        for nm in ("forgetting_free", "forgetting_contact"):
            mu = in_range(nm, getattr(self, nm), 0.0, 1.0)
            if mu < 1.0:  # mu = 1: no forgetting (an infinite memory), allowed
                in_range(nm, mu, FORGETTING_MIN, 1.0, lower_inclusive=True,
                         why=f"(a forgetting memory 1/(1 - mu) of at least "
                             f"{1 / (1 - FORGETTING_MIN):.3g} samples; {mu:.6g} gives "
                             f"{1 / (1 - mu):.3g})")
        if self.projection not in PROJECTIONS:
            raise ParameterError("projection", f"must be one of {', '.join(PROJECTIONS)}, "
                                 f"got {self.projection!r}")
        for nm, unit in (("mass_bounds_kg", "kg"), ("viscous_bounds_n_s_per_m", "N s/m"),
                         ("coulomb_bounds_n", "N"), ("disturbance_bounds_n", "N"),
                         ("damping_bounds_n_s_per_m", "N s/m"),
                         ("stiffness_bounds_n_per_m", "N/m"), ("offset_bounds_n", "N")):
            b = _bounds(nm.rsplit("_bounds", 1)[0] + "_bounds", getattr(self, nm), unit)
            object.__setattr__(self, nm, b)
        for nm, p in (("initial_free", 4), ("initial_contact", 3)):
            v = getattr(self, nm)
            if v is not None:
                v = tuple(float(a) for a in v)
                if len(v) != p or not all(math.isfinite(a) for a in v):
                    raise ParameterError(nm, f"expected {p} finite numbers, got {getattr(self, nm)!r}")
                object.__setattr__(self, nm, v)
        positive("initial_covariance", self.initial_covariance)
        positive("filter_cutoff", self.filter_cutoff_rad_s, "rad/s")
        if isinstance(self.filter_order, bool) or self.filter_order not in range(1, 7):
            raise ParameterError("filter_order", f"must be an integer in [1, 6], got {self.filter_order!r}")
        positive("coulomb_smoothing", self.coulomb_smoothing_m_per_s, "m/s")
        if self.coulomb_velocity_window_s is not None:
            positive("coulomb_velocity_window", self.coulomb_velocity_window_s, "s")
        for nm in ("coulomb_window_from_noise", "coulomb_noise_correction"):
            if not isinstance(getattr(self, nm), bool):
                raise ParameterError(nm, f"must be true or false, got {getattr(self, nm)!r}")
        if isinstance(self.coulomb_velocity_order, bool) or self.coulomb_velocity_order not in (3, 5, 7):
            raise ParameterError("coulomb_velocity_order",
                                 f"must be 3, 5 or 7, got {self.coulomb_velocity_order!r}")
        if self.current_hold not in ("zoh", "sampled"):
            raise ParameterError("current_hold", f"must be zoh or sampled, got {self.current_hold!r}")
        if self.contact_threshold_n is not None:
            positive("contact_threshold", self.contact_threshold_n, "N")
        if self.contact_after_s is not None:
            in_range("contact_after", self.contact_after_s, -math.inf, math.inf, unit="s")
        in_range("min_phase", self.min_phase_s, 0.0, math.inf, lower_inclusive=True, unit="s")
        in_range("transition_guard", self.transition_guard_s, 0.0, math.inf,
                 lower_inclusive=True, unit="s")
        in_range("convergence_rtol", self.convergence_rtol, 0.0, 1.0, upper_inclusive=False)
        in_range("convergence_hold", self.convergence_hold_s, 0.0, math.inf,
                 lower_inclusive=True, unit="s")
        positive("alpha", self.alpha)


# --------------------------------------------------------------------------
# results


@frozen
class ParameterEstimate:
    """One identified parameter (SI units, see ``unit``).

    Attributes
    ----------
    name, symbol, unit : str
        E.g. ``"mass"``, ``"M_m"``, ``"kg"`` (:data:`FREE_PARAMETERS`,
        :data:`CONTACT_PARAMETERS`).  Values are in units of the nominal
        thrust coefficient (module docstring).
    value : float
        Final estimate.
    std_error : float
        Standard error (1 sigma) of ``value`` (module docstring).
    converged : bool
        Stayed in its tolerance band for ``convergence_hold_s``, determined
        by the data and (contact) not limited by the velocity window inside
        ``sigma`` (module docstring, "Convergence and uncertainty",
        "Coulomb friction under noise").
    convergence_time_s : float
        Log time from which it stays in the band (nan: never).
    tolerance : float
        Half-width of the band.
    lower_bound, upper_bound : float
        Projection box.
    at_bound : bool
        Final value on a bound.
    projection_events : int
        Samples at which the projection changed this component.
    """

    name: str
    symbol: str
    unit: str
    value: float
    std_error: float
    converged: bool
    convergence_time_s: float
    tolerance: float
    lower_bound: float
    upper_bound: float
    at_bound: bool
    projection_events: int


@frozen
class PhaseIdentification:
    """Result of one regression (free motion, eq. (42), or contact, eq. (45)).

    Attributes
    ----------
    phase : str
        ``"free"`` or ``"contact"``.
    parameters : tuple of ParameterEstimate
        In the order of :data:`FREE_PARAMETERS` / :data:`CONTACT_PARAMETERS`.
    n_samples : int
        Samples used.
    start_time_s, end_time_s : float
        First and last sample time used.
    forgetting_factor : float
        ``mu``.
    residual_rms_n : float
        RMS of the filtered equation error at the final estimate [N].
    output_rms_n : float
        RMS of the filtered output ``u`` [N].
    condition_number : float
        Of the normalised information matrix over the phase.
    """

    phase: str
    parameters: tuple[ParameterEstimate, ...]
    n_samples: int
    start_time_s: float
    end_time_s: float
    forgetting_factor: float
    residual_rms_n: float
    output_rms_n: float
    condition_number: float

    def __getitem__(self, name: str) -> ParameterEstimate:
        for p in self.parameters:
            if p.name == name or p.symbol == name:
                return p
        raise KeyError(name)

    @property
    def values(self) -> np.ndarray:
        """Final estimates as an array."""
        return np.array([p.value for p in self.parameters])


@frozen(eq=False)
class IdentificationResult:
    """Result of :func:`identify`.

    Attributes
    ----------
    free : PhaseIdentification or None
        Plant, eq. (42) (None: no free-motion samples; the nominal plant
        ``(M_mn, 0, 0, 0)`` is then used for the RFOB).
    contact : PhaseIdentification or None
        Environment, eq. (45) (None: no contact samples).
    plant_used : tuple of float
        ``(M_m, k_vsc, k_clmb, F_d)`` used by the RFOB [kg, N s/m, N, N].
    phase_source : str
        ``"column"``, ``"time"`` (``contact_after_s``), ``"force"`` (force
        column above the threshold) or ``"rfob"`` (RFOB estimate above the
        threshold).
    contact_threshold_n : float or None
        Threshold used for detection [N].
    contact_samples, free_samples : int
        Samples classified (before guards).
    rfob_error_rms_n, rfob_error_max_n : float or None
        RFOB estimate (Fig. 3, identified plant) minus force column over
        contact samples [N]; None without a force column.
    design_inputs : DesignInputs or None
        Inputs of :func:`rfob_cli.synthesis.rules.design` implied by the estimates:
        identified mass, ``K_Fn``, ``g_v``, ``alpha`` and the significant
        environment terms (``D > 3 se`` and ``D/M > 1e-3 g_v``; ``K > 3 se``
        and ``K/M > 1e-6 g_v^2``), which fix ``env``; None when no contact
        phase was identified or neither term is significant.
    sample_time_s : float
        ``Ts`` of the log.
    options : IdentificationOptions
    traces : Mapping of str to ndarray
        Per-sample columns for CSV export (one row per log row; each formed
        when first read): ``t_s``,
        ``contact`` (1/0), ``used`` (1 where a regression used the row),
        ``force_load_hat_n`` (RFOB, Fig. 3), ``force_n`` (if logged), and the
        running estimate of every parameter (``mass_kg``,
        ``viscous_friction_n_s_per_m``, ``coulomb_friction_n``,
        ``disturbance_n``, ``damping_n_s_per_m``, ``stiffness_n_per_m``,
        ``offset_n``; nan before the phase's first sample).
    warnings : tuple of str
        Findings to read (not converged, at a bound, missing phase, ...).
    units : str
        ``"physical"`` (``thrust_calibrated``: ``K_Fn = K_F``) or
        ``"nominal"`` (every estimate is ``K_Fn/K_F`` times the physical
        value).
    units_note : str
        The same in a sentence, with ``K_Fn``, for the output.
    log_columns : tuple of str
        Each used log column: its header cell, unit and conversion to SI
        (:meth:`rfob_cli.identification.logs.ColumnInfo.describe`).
    phase_rule : str
        How the samples were split into free and contact, with the
        threshold and the separation found (module docstring, "Phases").
    phase_runs : tuple of str
        Each run of a phase with its lines and times (at most 8, then a
        count).
    position_noise_m : float
        Position noise estimated from the log (fourth differences,
        :func:`~rfob_cli.identification.regressors.position_noise_std`; on a
        lattice found under noise, the noise about it,
        :func:`~rfob_cli.identification.regressors.noisy_lattice`) [m].
    coulomb_velocity_window_used_s : float
        Span ``2 m Ts`` of the velocity inside ``sigma`` used [s] (module
        docstring, "Coulomb friction under noise").
    coulomb_velocity_noise_ratio : float
        Standard deviation of the noise of that velocity (for the estimated
        position noise) over ``v_s``, which ``sigma`` was corrected for (0:
        no correction).
    position_quantum_m : float
        Quantum of a position logged on a lattice (encoder counts), exactly
        or under noise added after the quantiser, 0 when it is not
        (:func:`~rfob_cli.identification.regressors.quantisation_step`,
        :func:`~rfob_cli.identification.regressors.noisy_lattice`) [m].
    filter_warmup_s : float
        Time at the start of each segment of a phase that the filter runs
        over and the regression does not use [s] (module docstring,
        "Signals and filters"; 0 for a noise-free log).
    """

    free: PhaseIdentification | None
    contact: PhaseIdentification | None
    plant_used: tuple[float, float, float, float]
    phase_source: str
    contact_threshold_n: float | None
    contact_samples: int
    free_samples: int
    rfob_error_rms_n: float | None
    rfob_error_max_n: float | None
    design_inputs: DesignInputs | None
    sample_time_s: float
    options: IdentificationOptions
    traces: Mapping = field(repr=False)
    warnings: tuple[str, ...] = ()
    units: str = "nominal"
    units_note: str = ""
    log_columns: tuple[str, ...] = ()
    phase_rule: str = ""
    phase_runs: tuple[str, ...] = ()
    position_noise_m: float = 0.0
    coulomb_velocity_window_used_s: float = 0.0
    coulomb_velocity_noise_ratio: float = 0.0
    position_quantum_m: float = 0.0
    filter_warmup_s: float = 0.0

    @property
    def converged(self) -> bool:
        """Every identified parameter converged."""
        ps = [p for ph in (self.free, self.contact) if ph is not None for p in ph.parameters]
        return bool(ps) and all(p.converged for p in ps)


@frozen(eq=False)
class RlsRun:
    """Trajectory of :func:`recursive_least_squares`.

    Attributes
    ----------
    estimates : ndarray, shape (n, p)
        ``delta(t)`` after each sample.
    events : ndarray of bool, shape (n, p)
        Where the projection changed a component.
    covariance : ndarray, shape (p, p)
        Final ``Gamma`` (eq. (43)) in the parameters' own coordinates.
    initial_covariance : ndarray, shape (p, p)
        ``Gamma(0)`` used (isotropic in normalised coordinates).
    information : ndarray, shape (p, p)
        Final ``R = Gamma^{-1}``.
    information_squared : ndarray, shape (p, p)
        Final ``sum mu^(2(t-k)) rho_k rho_k^T``.
    sequential_steps : int
        Samples stepped sequentially (dense projection events).
    relative_pivot : ndarray, shape (n,)
        Smallest relative Cholesky pivot of the normalised information
        matrix ``R_t`` after each sample (:func:`_spd_inverse`); below
        :data:`SINGULAR_PIVOT` the estimate of that sample is not
        determined by the data in the forgetting window.
    """

    estimates: np.ndarray
    events: np.ndarray
    covariance: np.ndarray
    initial_covariance: np.ndarray
    information: np.ndarray
    information_squared: np.ndarray
    sequential_steps: int
    relative_pivot: np.ndarray


# --------------------------------------------------------------------------
# small SPD systems, batched (struct of arrays)


def _spd_inverse(R: dict, pivots: list | None = None) -> dict:
    """Inverses of many small SPD matrices by Cholesky, vectorised.

    ``R[(i, j)]`` (``i >= j``) holds entry ``(i, j)`` of every matrix as an
    array; the result has the same layout.  A few dozen array operations
    for p <= 4 -- several times faster than ``numpy.linalg.inv`` on a stack.

    When ``pivots`` is a list, the smallest relative Cholesky pivot
    ``d_j / R_jj`` of each matrix (``d_j`` the squared diagonal of the
    factor) is appended to it: it lies between ``1/cond(R)`` and 1, so a
    tiny value marks a matrix that is singular to working precision, whose
    "inverse" (pivots clamped at 1e-300) is rounding noise.
    """
    p = max(i for i, _ in R) + 1
    L = {}
    worst = None
    for j in range(p):
        sq = R[(j, j)].copy()
        for k in range(j):
            sq -= L[(j, k)] * L[(j, k)]
        if pivots is not None:
            with np.errstate(divide="ignore", invalid="ignore"):
                rel = sq / R[(j, j)]
            rel = np.where(np.isfinite(rel), rel, 0.0)
            worst = rel if worst is None else np.minimum(worst, rel)
        np.maximum(sq, 1e-300, out=sq)
        ljj = np.sqrt(sq)
        L[(j, j)] = ljj
        inv = 1.0 / ljj
        for i in range(j + 1, p):
            v = R[(i, j)].copy()
            for k in range(j):
                v -= L[(i, k)] * L[(j, k)]
            v *= inv
            L[(i, j)] = v
    M = {}  # L^-1, lower triangular
    for i in range(p):
        M[(i, i)] = 1.0 / L[(i, i)]
        for j in range(i - 1, -1, -1):
            v = L[(i, j)] * M[(j, j)]
            for k in range(j + 1, i):
                v += L[(i, k)] * M[(k, j)]
            v *= -M[(i, i)]
            M[(i, j)] = v
    out = {}
    for i in range(p):
        for j in range(i + 1):
            v = M[(i, i)] * M[(i, j)]
            for k in range(i + 1, p):
                v += M[(k, i)] * M[(k, j)]
            out[(i, j)] = v
    if pivots is not None:
        pivots.append(worst)
    return out


# --------------------------------------------------------------------------
# RLS with projection


def _conditional_freeze_py(prev: list, cand: list, lo: list, hi: list, R: list):
    """``"conditional"`` projection: freeze the components whose update would leave
    the box and re-solve the others given the frozen ones (Python floats, the
    operations of ``conditional_freeze`` in the C kernel).

    ``delta_F = cand_F - R_FF^{-1} R_FA (delta_A - cand_A)`` minimises the
    RLS cost ``(delta - cand)^T R (delta - cand)`` (``R = Gamma(t)^{-1}``)
    over the free components ``F`` with the frozen ones ``A`` held at their
    previous values; repeated while a re-solved component leaves the box.
    """
    p = len(cand)
    frozen = [False] * p
    new = list(cand)
    for _ in range(p):
        out = [i for i in range(p) if not frozen[i] and (new[i] < lo[i] or new[i] > hi[i])]
        if not out:
            break
        for i in out:
            frozen[i] = True
        fixed = [i for i in range(p) if frozen[i]]
        free = [i for i in range(p) if not frozen[i]]
        new = list(cand)
        for i in fixed:
            new[i] = prev[i]
        if free:
            # solve R_FF d = R_FA (prev_A - cand_A); new_F = cand_F - d
            m = len(free)
            a = [[R[i][j] for j in free] for i in free]
            b = [sum(R[i][k] * (prev[k] - cand[k]) for k in fixed) for i in free]
            singular = False
            for c in range(m):  # Gaussian elimination (SPD: no pivoting)
                piv = a[c][c]
                if not piv > 0.0:
                    # R_FF singular to working precision (information
                    # forgotten): no coupling to re-solve with, plain freeze.
                    singular = True
                    break
                for r in range(c + 1, m):
                    f = a[r][c] / piv
                    if f:
                        row_r, row_c = a[r], a[c]
                        for q in range(c, m):
                            row_r[q] -= f * row_c[q]
                        b[r] -= f * b[c]
            if singular:
                continue
            d = [0.0] * m
            for c in range(m - 1, -1, -1):
                acc = b[c]
                for q in range(c + 1, m):
                    acc -= a[c][q] * d[q]
                d[c] = acc / a[c][c]
            for c, i in enumerate(free):
                new[i] = cand[i] - d[c]
    return new, frozen


def _project(mode: str, prev: np.ndarray, cand: np.ndarray, lo: np.ndarray, hi: np.ndarray,
             R: list | None = None):
    """One projection step; returns (new, changed mask)."""
    if mode == "conditional":
        new, frozen = _conditional_freeze_py(prev.tolist(), cand.tolist(), lo.tolist(), hi.tolist(), R)
        return np.array(new), np.array(frozen, dtype=bool)
    if mode == "freeze":
        out = (cand < lo) | (cand > hi)
        return np.where(out, prev, cand), out
    if mode == "clip":
        new = np.minimum(np.maximum(cand, lo), hi)
        return new, new != cand
    if mode == "literal":
        frozen = (prev <= lo) | (prev >= hi)
        return np.where(frozen, prev, cand), frozen & (cand != prev)
    return cand, np.zeros(cand.shape, dtype=bool)


def _event_rows(mode: str, prev_first: np.ndarray, cand: np.ndarray, lo, hi) -> np.ndarray:
    """Rows of a block of candidates at which the projection acts (given
    that it did not act before in the block)."""
    if mode in ("conditional", "freeze", "clip"):
        return np.flatnonzero(((cand < lo) | (cand > hi)).any(axis=1))
    if mode == "literal":
        prev = np.vstack([prev_first[None, :], cand[:-1]])
        return np.flatnonzero(((prev <= lo) | (prev >= hi)).any(axis=1))
    return np.empty(0, dtype=np.int64)


def recursive_least_squares(regressors, outputs, *, forgetting: float, lower, upper,
                            initial, projection: str = "conditional",
                            initial_covariance: float = 1e6,
                            constant_column: int | None = None, backend: str = "auto") -> RlsRun:
    """RLS with forgetting and projection, eqs. (43)-(44) / (46)-(47).

    Parameters
    ----------
    regressors : ndarray, shape (n, p)
        ``rho(t)`` row by row.
    outputs : ndarray, shape (n,)
        ``u(t)``.
    forgetting : float
        ``mu`` in (0, 1].
    lower, upper : array_like, shape (p,)
        The box ``delta_min <= delta <= delta_max``.
    initial : array_like, shape (p,)
        ``delta(0)``, inside the box.
    projection : str
        See the module docstring ("Projection").
    initial_covariance : float
        ``Gamma(0) = c T T^T`` with ``T`` the normalising transformation
        (centring on column means, unit RMS); returned in the result.
    constant_column : int or None
        Index of a column that is identically 1 (used for centring).
    backend : str
        ``"auto"`` (default): the C recursion of the simulation kernel
        (:func:`rfob_cli.simulation.kernel.rls_rows`, one pass, sample by
        sample) when it is compiled, else the numpy block evaluation;
        ``"c"`` or ``"python"`` to force one (``"c"`` raises RuntimeError
        without the kernel).  The two agree to rounding (~1e-12 relative,
        ``tests/test_identify.py``).

    Returns
    -------
    RlsRun
        Equal, to rounding, to stepping eq. (43) sample by sample from
        ``delta(0)``, ``Gamma(0)``.
    """
    if backend not in ("auto", "c", "python"):
        raise ValueError(f"backend must be 'auto', 'c' or 'python', got {backend!r}")
    rho = np.asarray(regressors, dtype=np.float64)
    y = np.asarray(outputs, dtype=np.float64)
    n, p = rho.shape
    mu = float(forgetting)
    lo = np.asarray(lower, dtype=np.float64)
    hi = np.asarray(upper, dtype=np.float64)
    theta0 = np.asarray(initial, dtype=np.float64)
    # normalising coordinates: theta' = G theta, rho' = rho G^-1
    G = np.eye(p)
    mean = rho.mean(axis=0) if n else np.zeros(p)
    for j in range(p):
        if j == constant_column:
            continue
        c = mean[j] if constant_column is not None else 0.0
        s = math.sqrt(float(np.mean((rho[:, j] - c) ** 2))) if n else 1.0
        s = s if s > 0 else 1.0
        G[j, j] = s
        if constant_column is not None:
            G[constant_column, j] = c
    Gi = np.linalg.inv(G)
    if n == 0:
        P0 = Gi @ (np.eye(p) * float(initial_covariance)) @ Gi.T
        return RlsRun(estimates=np.empty((0, p)), events=np.zeros((0, p), dtype=bool),
                      covariance=P0, initial_covariance=P0, information=np.linalg.inv(P0),
                      information_squared=np.zeros((p, p)), sequential_steps=0,
                      relative_pivot=np.empty(0))
    r_prior = 1.0 / float(initial_covariance)
    b0 = r_prior * (G @ theta0)
    if backend != "python":
        from rfob_cli.simulation import kernel  # lazy: ctypes only where the recursion runs

        # the window's second moment before the recursion: its temporaries are
        # gone when the kernel's trajectories are allocated (memory)
        R2p = _second_moment(_normalised(rho[_window_start(n, mu):], Gi), mu)
        c_run = kernel.rls_rows(rho, y, forgetting=mu, r_prior=r_prior, b0=b0, G=G, Gi=Gi,
                                lower=lo, upper=hi, initial=theta0, projection=projection)
        if c_run is not None:
            est, events, pivot, Rp, Pp, seq_steps = c_run
            return _rls_result(est, events, pivot, Rp, Pp, seq_steps, R2p, G, Gi, initial_covariance)
        if backend == "c":
            raise RuntimeError("the C kernel (rfob_rls_strided) is not available")
    # time-last layout: every matrix entry is one contiguous array over t
    rt = _normalised(rho, Gi)                                   # rho', (p, n)
    pairs = [(i, j) for i in range(p) for j in range(i + 1)]
    prods = np.empty((len(pairs), n))
    for k, (i, j) in enumerate(pairs):
        np.multiply(rt[i], rt[j], out=prods[k])
    Rf = recursive_filter_last(prods, mu, np.array([r_prior if i == j else 0.0
                                                     for i, j in pairs]))
    Rd = {pr: Rf[k] for k, pr in enumerate(pairs)}
    pivots: list = []
    Pd = _spd_inverse(Rd, pivots)

    def sym(d, i, j):
        return d[(i, j)] if i >= j else d[(j, i)]

    Bt = recursive_filter_last(rt * y, mu, b0)                 # B', (p, n)
    Wt = np.empty((p, n))                                       # unprojected, primed
    for i in range(p):
        acc = sym(Pd, i, 0) * Bt[0]
        for j in range(1, p):
            acc += sym(Pd, i, j) * Bt[j]
        Wt[i] = acc
    est = _times(Gi, Wt)
    events = np.zeros((n, p), dtype=bool)
    seq_steps = 0
    def gains(t0, t1):
        """Gains ``K_t = Gamma(t) rho(t)`` (theta coordinates), rows t0..t1-1."""
        kp = np.empty((p, t1 - t0))
        for i in range(p):
            acc = sym(Pd, i, 0)[t0:t1] * rt[0, t0:t1]
            for j in range(1, p):
                acc += sym(Pd, i, j)[t0:t1] * rt[j, t0:t1]
            kp[i] = acc
        return _times(Gi, kp)

    def mat(d, t):
        return np.array([[sym(d, i, j)[t] for j in range(p)] for i in range(p)])

    Gl = G.tolist()

    def info(t):
        """``R_t = Gamma(t)^{-1}`` in theta coordinates (nested lists)."""
        return _info_theta(Gl, mat(Rd, t).tolist())

    mode = projection
    s = -1                      # last sample with a known estimate
    theta_s = theta0.copy()
    delta = np.zeros(p)         # b'_s - B'_s (zero at the prior)
    block = 64
    while mode != "none" and s < n - 1:
        a0 = s + 1
        a1 = min(n, a0 + block)
        cand = est[a0:a1]       # unprojected estimates ...
        if np.any(delta):       # ... plus the decaying effect of the last event
            decay = mu ** np.arange(a0 - s, a1 - s, dtype=np.float64)
            corr = np.empty((p, a1 - a0))
            for i in range(p):
                acc = sym(Pd, i, 0)[a0:a1] * delta[0]
                for j in range(1, p):
                    acc = acc + sym(Pd, i, j)[a0:a1] * delta[j]
                corr[i] = acc * decay
            cand = cand + _times(Gi, corr)
        ev = _event_rows(mode, theta_s, cand, lo, hi)
        if len(ev) == 0:
            est[a0:a1] = cand
            delta = delta * mu ** (a1 - 1 - s)
            s = a1 - 1
            theta_s = est[s]
            block = min(2 * block, 1 << 16)
            continue
        e = a0 + int(ev[0])
        est[a0:e] = cand[: e - a0]
        prev = est[e - 1] if e > a0 else theta_s
        new, chg = _project(mode, prev, cand[e - a0], lo, hi, info(e))
        est[e] = new
        events[e] = chg
        # step sequentially while events are dense
        t, steps = _sequential(mode, e + 1, est, events, gains, rho, y, lo, hi, info)
        seq_steps += steps
        s = t
        theta_s = est[s].copy()
        delta = np.array(_matvec(mat(Rd, s).tolist(), _matvec(Gl, theta_s.tolist()))) - Bt[:, s]
        block = 64
    return _rls_result(est, events, pivots[0], mat(Rd, n - 1), mat(Pd, n - 1), seq_steps,
                       _second_moment(rt[:, _window_start(n, mu):], mu), G, Gi, initial_covariance)


def _times(A: np.ndarray, V: np.ndarray) -> np.ndarray:
    """``(A V)^T`` for a small ``A`` (p, p) and ``V`` (p, m), each entry
    summed in the order of the C recursion (``rfob_rls_strided``'s ``matvec``)."""
    p = A.shape[0]
    out = np.empty((V.shape[1], p))
    for i in range(p):
        acc = A[i, 0] * V[0]
        for j in range(1, p):
            acc += A[i, j] * V[j]
        out[:, i] = acc
    return out


def _matvec(A: list, x: list) -> list:
    """``A x`` on Python floats, in the order of ``matvec`` in the C kernel."""
    out = []
    for row in A:
        acc = row[0] * x[0]
        for j in range(1, len(x)):
            acc += row[j] * x[j]
        out.append(acc)
    return out


def _info_theta(G: list, R: list) -> list:
    """``G^T R G`` on Python floats, in the order of ``info_theta`` in the C
    kernel (the information matrix in theta coordinates)."""
    def times(A, B):  # A B, each entry summed from 0.0 over k = 0, 1, ...
        out = []
        for row in A:
            line = []
            for j in range(len(B[0])):
                acc = 0.0
                for k, a in enumerate(row):
                    acc += a * B[k][j]
                line.append(acc)
            out.append(line)
        return out

    return times([list(col) for col in zip(*G)], times(R, G))


def _normalised(rho: np.ndarray, Gi: np.ndarray) -> np.ndarray:
    """``(rho G^-1)^T``, shape (p, n): each entry summed in the order of the
    C recursion (``rfob_rls_strided``), so both evaluations start from the same
    numbers."""
    n, p = rho.shape
    out = np.zeros((p, n))
    for i in range(p):
        for j in range(p):
            if Gi[j, i] != 0.0:  # G^-1 is sparse: diagonal plus the constant's row
                out[i] += rho[:, j] * Gi[j, i]
    return out


def _second_moment(rt_window: np.ndarray, mu: float) -> np.ndarray:
    """``sum_k mu^(2(t-k)) rho'_k rho'_k^T`` of the normalised regressors
    ``rt_window`` (p, m) of the forgetting window (:func:`_window_start`)."""
    m = rt_window.shape[1]
    w2 = np.exp(2.0 * math.log(mu) * np.arange(m - 1, -1, -1.0)) if mu < 1 else 1.0
    return (rt_window * w2) @ rt_window.T


def _rls_result(est, events, pivot, Rp, Pp, seq_steps, R2p, G, Gi, initial_covariance) -> RlsRun:
    """The :class:`RlsRun` of a trajectory, from the final ``R_t``, ``P_t``
    and the window's weighted second moment ``R2p`` (:func:`_second_moment`)
    in normalised coordinates: final covariance and weighted second moment
    in theta coordinates."""
    p = Rp.shape[0]
    P = Gi @ Pp @ Gi.T
    R = G.T @ Rp @ G
    R2 = G.T @ R2p @ G
    P0 = Gi @ (np.eye(p) * float(initial_covariance)) @ Gi.T
    return RlsRun(estimates=est, events=events, covariance=P, initial_covariance=P0,
                  information=R, information_squared=R2, sequential_steps=seq_steps,
                  relative_pivot=pivot)


def _window_start(n: int, mu: float) -> int:
    """First sample whose forgetting weight ``mu^(n-1-k)`` exceeds e^-40."""
    if mu >= 1.0:
        return 0
    return max(0, n - 1 - int(40.0 / -math.log(mu)))


def _sequential(mode, start, est, events, gains, rho, y, lo, hi, info):
    """Step eq. (43) from ``start`` until ``_QUIET`` event-free steps (or the
    end); returns (last index stepped, number of steps)."""
    n, p = est.shape
    if start >= n:
        return n - 1, 0
    theta = est[start - 1].tolist()
    lo_l = lo.tolist()
    hi_l = hi.tolist()
    quiet = 0
    steps = 0
    chunk = 64
    t = start
    rng = range(p)
    while t < n:
        t1 = min(n, t + chunk)
        chunk = min(4 * chunk, 4096)
        Kc = gains(t, t1).tolist()
        rc = rho[t:t1].tolist()
        yc = y[t:t1].tolist()
        for j in range(t1 - t):
            r = rc[j]
            k = Kc[j]
            err = yc[j]
            for i in rng:
                err -= r[i] * theta[i]
            cand = [theta[i] + k[i] * err for i in rng]
            ev = False
            if mode == "conditional":
                for i in rng:
                    if cand[i] < lo_l[i] or cand[i] > hi_l[i]:
                        ev = True
                        break
                if ev:
                    cand, chg = _conditional_freeze_py(theta, cand, lo_l, hi_l, info(t + j))
                    events[t + j] = chg
            elif mode == "freeze":
                for i in rng:
                    if cand[i] < lo_l[i] or cand[i] > hi_l[i]:
                        cand[i] = theta[i]
                        events[t + j, i] = True
                        ev = True
            elif mode == "clip":
                for i in rng:
                    c = cand[i]
                    if c < lo_l[i]:
                        cand[i] = lo_l[i]
                        events[t + j, i] = True
                        ev = True
                    elif c > hi_l[i]:
                        cand[i] = hi_l[i]
                        events[t + j, i] = True
                        ev = True
            elif mode == "literal":
                for i in rng:
                    if theta[i] <= lo_l[i] or theta[i] >= hi_l[i]:
                        if cand[i] != theta[i]:
                            events[t + j, i] = True
                        cand[i] = theta[i]
                        ev = True
            theta = cand
            est[t + j] = theta
            steps += 1
            if ev:
                quiet = 0
            else:
                quiet += 1
                if quiet >= _QUIET:
                    return t + j, steps
        t = t1
    return n - 1, steps


# --------------------------------------------------------------------------
# convergence and uncertainty


def convergence_times(time_s: np.ndarray, estimates: np.ndarray, tolerance: np.ndarray,
                      rows: np.ndarray | None = None) -> np.ndarray:
    """Time from which each column stays within ``tolerance`` of its final value.

    Returns nan for a column whose last sample is outside its band (cannot
    happen: the final value is inside) -- and the time of the first sample
    when the estimate never leaves the band.  ``rows``: the index into
    ``time_s`` of each row of ``estimates`` (default: row ``k`` at
    ``time_s[k]``).
    """
    est = np.asarray(estimates)
    tol = np.asarray(tolerance)
    res = np.empty(est.shape[1])
    for i in range(est.shape[1]):  # a column at a time: no (n, p) temporaries
        col = est[:, i]
        out = np.abs(col - col[-1]) > tol[i]
        last = out.size - 1 - int(np.argmax(out[::-1]))  # last sample outside the band
        k = last + 1 if out[last] else 0
        res[i] = time_s[k if rows is None else rows[k]] if k < est.shape[0] else math.nan
    return res


#: HAC bandwidth of :func:`_covariance`, in first zero crossings of the
#: residuals' autocorrelation.
HAC_BANDWIDTH = 4.0


def _parzen(L: int) -> np.ndarray:
    """Parzen lag window ``k(l/L)``, ``l = 0..L-1`` (its spectral window is
    non-negative: the HAC matrix stays positive semi-definite)."""
    x = np.arange(L, dtype=np.float64) / L
    return np.where(x <= 0.5, 1.0 - 6.0 * x * x + 6.0 * x ** 3, 2.0 * (1.0 - x) ** 3)


def _covariance(run: RlsRun, rho: np.ndarray, y: np.ndarray, mu: float) -> tuple[np.ndarray, float]:
    """Covariance of the final estimate (HAC sandwich) and the weighted
    residual RMS (module docstring, "Convergence and uncertainty")."""
    k0 = _window_start(rho.shape[0], mu)
    rho = rho[k0:]
    y = y[k0:]
    n, p = rho.shape
    theta = run.estimates[-1]
    res = y - rho @ theta
    w = np.exp(math.log(mu) * np.arange(n - 1, -1, -1.0)) if mu < 1 else np.ones(n)
    sw = w.sum()
    n_eff = sw * sw / (w * w).sum()
    rms = math.sqrt(float((w * res * res).sum() / sw))
    dof = n_eff / (n_eff - p) if n_eff > p + 1 else 1.0
    # the scores g_k = w_k rho_k e_k of the last m samples (weights below
    # e^-6 beyond, or a long log without forgetting: scaled below), their
    # autocovariances by FFT, summed with Parzen weights
    # over L = HAC_BANDWIDTH first zero crossings of the residuals'
    # autocorrelation (at least 2 lags)
    m = int(min(n, max(64, 4.0 * n_eff), 1 << 16))
    e = res[-m:]
    g = rho[-m:] * (w[-m:] * e)[:, None]
    nfft = 1 << int(math.ceil(math.log2(2 * m)))
    r = e - e.mean()
    L = 1
    if m > 8 and np.any(r):
        f = np.fft.rfft(r, nfft)
        ac = np.fft.irfft(f * np.conj(f), nfft)[:m]
        neg = np.flatnonzero(ac <= 0.0)
        L = int(neg[0]) if neg.size else m
    L = int(min(m - 1, max(2, round(HAC_BANDWIDTH * L))))
    kern = _parzen(L)
    G = [np.fft.rfft(g[:, i], nfft) for i in range(p)]
    S = np.empty((p, p))
    for i in range(p):
        for j in range(i, p):
            c = np.fft.irfft(G[i] * np.conj(G[j]), nfft)  # c[l] = sum_k g_i[k+l] g_j[k], l mod nfft
            v = c[0] + float(np.dot(kern[1:], c[1:L] + c[nfft - 1:nfft - L:-1]))
            S[i, j] = S[j, i] = v
    if m < n:
        # samples before the last m (no forgetting, a long log): their scores'
        # variances added, their correlation taken as that of the last m
        g_all = rho * (w * res)[:, None]
        a = np.sqrt(np.einsum("ki,ki->i", g_all, g_all) / np.maximum(np.einsum("ki,ki->i", g, g), 1e-300))
        S = S * np.outer(a, a)
    P = run.covariance
    return dof * (P @ S @ P), rms


def _covariance_union(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The covariance ``L V max(Lambda, 1) V^T L^T`` (``a = L L^T``, ``L^-1 b L^-T
    = V Lambda V^T``): at least ``a`` and at least ``b`` in every direction
    (the larger of two estimates of the same error, module docstring,
    "Convergence and uncertainty")."""
    try:
        chol = np.linalg.cholesky(a)
    except np.linalg.LinAlgError:  # a singular sandwich: no direction to compare in
        return a + b
    m = np.linalg.solve(chol, np.linalg.solve(chol, b).T)
    lam, vec = np.linalg.eigh(0.5 * (m + m.T))
    lv = chol @ vec
    return (lv * np.maximum(lam, 1.0)) @ lv.T


#: Largest condition number of the (centred, scaled) normal matrix of the rows the staircase's
#: covariance is computed on (:func:`_requantised_covariance`); above, those rows hold too little
#: motion (a log that ends on a hold) and the standard errors are the residuals' alone, said.
REQUANTISE_MAX_COND = 1e8

#: Re-quantised copies of a staircase log (:func:`_requantised_covariance`),
#: at the lattice offsets ``(b + 1/2) q/B``, ``b = 0..B-1``.
REQUANTISE_COPIES = 8
#: Rows re-quantised: the last ``REQUANTISE_MEMORIES/(1 - mu)`` of the phase
#: (forgetting weights down to ``e^-2``, 98 % of the information), at most
#: ``REQUANTISE_MAX_ROWS``.
REQUANTISE_MEMORIES = 2.0
REQUANTISE_MAX_ROWS = 1 << 16


_NOT_PROPAGATED = ("{phase}: a staircase log, but the rows the forgetting factor keeps hold too little motion "
                   "(the log ends on a hold?) to propagate the quantiser's error: the standard errors are the "
                   "residuals' alone and can understate it")


def _requantised_covariance(log: MotionLog, opt: IdentificationOptions, mask: np.ndarray, idx: np.ndarray,
                            rho: np.ndarray, mu: float, quantum: float, half_width: int, noise_ratio: float,
                            warm: int, coefficients) -> np.ndarray | None:
    """Covariance of a phase's final estimate from the quantiser's
    staircase (module docstring, "Convergence and uncertainty"); None where
    the rows it is computed on cannot carry it (:data:`REQUANTISE_MAX_COND`).

    The motion is smoothed off the lattice (Savitzky-Golay, the window of
    ``sigma``) and quantised again at :data:`REQUANTISE_COPIES` offsets of
    the lattice; each copy's staircase ``dx`` changes the residual of the
    regression by ``-F[a_acc dx'' + a_vel dx' + a_sig d sigma + a_pos dx]``
    (``d sigma`` exact, through the ``tanh``) and the weighted
    least-squares estimate, to first order, by ``P sum_k w_k rho_k
    d_k``.  The covariance is the mean of the outer products of these
    changes: the staircase's own colour, through the differences, the window
    of ``sigma`` and the filter, without modelling it.

    Parameters
    ----------
    log : MotionLog
        The log (its positions on a lattice of ``quantum`` with less noise
        than half of it).
    opt : IdentificationOptions
        The options of the identification.
    mask, idx, rho : numpy.ndarray
        The phase's usable rows (bool, the log's length), the rows its
        regression used and its filtered regressors there.
    mu : float
        The phase's forgetting factor.
    quantum : float
        The lattice's step [m].
    half_width : int
        The window of ``sigma`` (chosen for the quantum).
    noise_ratio : float
        The correction of ``sigma`` (:func:`_sigma_half_width`).
    warm : int
        Rows of the filter's warm-up (:func:`_warmup_samples`).
    coefficients : sequence of 4 floats
        ``a_acc, a_vel, a_sig, a_pos``: free motion ``M, k_vsc, k_clmb, 0``;
        contact ``M, k_vsc + D_env, k_clmb, K_env``.

    Returns
    -------
    numpy.ndarray, shape (p, p)
    """
    from rfob_cli.simulation.kernel import lowpass_block_rows  # C, numpy fallback

    n = log.n_samples
    ts = log.sample_time_s
    m = half_width
    vs = opt.coulomb_smoothing_m_per_s
    k = idx.size if mu >= 1.0 else min(idx.size, int(math.ceil(REQUANTISE_MEMORIES / (1.0 - mu))))
    k = min(k, REQUANTISE_MAX_ROWS)
    # the window's rows: from the filter's warm-up before its first row (the
    # whole phase when it holds it all) to the phase's last, as a slice of the
    # mask from ``first`` (no array of the log's length)
    first = int(np.argmax(mask)) if k == idx.size else max(0, int(idx[idx.size - k]) - warm)
    first = int(np.argmax(mask[first:int(idx[-1]) + 1])) + first
    win = mask[first:int(idx[-1]) + 1]
    pad = 2 * m + 2  # every stencil of the window, and the smoothing's margin
    a0 = max(0, first - pad - m)
    b0 = min(n, int(idx[-1]) + 1 + pad + m)
    smooth = savgol_smooth(log.position_m[a0:b0], m, opt.coulomb_velocity_order)
    c = (np.arange(REQUANTISE_COPIES) + 0.5) / REQUANTISE_COPIES * quantum
    # row 0 the smoothed motion, then the staircases of the copies
    dx = np.empty((REQUANTISE_COPIES + 1, smooth.size))
    dx[0] = smooth
    dx[1:] = quantum * np.floor((smooth[None, :] - c[:, None]) / quantum + 0.5) + c[:, None] - smooth[None, :]
    # the velocity inside sigma (linear in the position: full stencils by
    # convolution, within m of the log's own ends as savgol_velocity)
    span = smooth.size
    dv = np.zeros(dx.shape)
    if span > 2 * m:
        kern = _savgol_row(m, opt.coulomb_velocity_order, 1)[::-1] / ts
        for i in range(dx.shape[0]):
            dv[i, m:span - m] = np.convolve(dx[i], kern, mode="valid")
    ends = ([(0, min(span, 3 * m + 1), 0, min(span, m))] if a0 == 0 else []) + (
        [(max(0, span - 3 * m - 1), span, max(0, span - m), span)] if b0 == n else [])
    for lo, hi, e0, e1 in ends:  # rows e0..e1-1 from a block lo..hi-1 that ends where the log does
        for i in range(dx.shape[0]):
            dv[i, e0:e1] = savgol_velocity(dx[i, lo:hi], ts, m, opt.coulomb_velocity_order)[e0 - lo:e1 - lo]
    v0, dv, dx = dv[0], dv[1:], dx[1:]
    # beyond 20 v_s (plus the largest change) tanh is 1 to working precision
    near = np.abs(v0) <= 20.0 * vs + float(np.max(np.abs(dv)))
    a_acc, a_vel, a_sig, a_pos = (float(v) for v in coefficients)
    parts, kept = [], []
    for a, b in _segments(win):
        a, b = a + first, b + first
        r0, r1 = a - a0, b - a0
        # minus the change of the residual's raw channel (sample times, copies)
        d = np.zeros((REQUANTISE_COPIES, b - a))
        at = np.flatnonzero(near[r0:r1])
        if at.size and a_sig != 0.0:
            s0 = np.tanh(v0[r0 + at] / vs)
            s1 = np.tanh((v0[r0 + at] + dv[:, r0 + at]) / vs)
            if noise_ratio > 0.0:
                s0 = corrected_sigma(s0, noise_ratio)
                s1 = corrected_sigma(s1, noise_ratio)
            d[:, at] = a_sig * (s1 - s0)
        d += (a_acc / (ts * ts)) * (dx[:, r0 + 1:r1 + 1] - 2.0 * dx[:, r0:r1] + dx[:, r0 - 1:r1 - 1])
        d += (a_vel / (2.0 * ts)) * (dx[:, r0 + 1:r1 + 1] - dx[:, r0 - 1:r1 - 1])
        d += a_pos * dx[:, r0:r1]
        skip = min(warm, (b - a) // 2)  # the regression's own warm-up
        parts.append(lowpass_block_rows(np.ascontiguousarray(d.T), opt.filter_cutoff_rad_s, ts,
                                        opt.filter_order)[skip:])
        kept.append(np.arange(a + skip, b))
    d = np.concatenate(parts) if len(parts) > 1 else parts[0]
    kept = np.concatenate(kept) if len(kept) > 1 else kept[0]
    del parts, dx, dv
    phi = rho[np.searchsorted(idx, kept)]
    # weighted least squares (rows weighted from the end, as the forgetting
    # does) in centred, scaled columns: z = phi T, theta = T theta_z
    w = np.exp(math.log(mu) * np.arange(kept.size - 1, -1, -1.0)) if mu < 1.0 else np.ones(kept.size)
    centre = np.average(phi, axis=0, weights=w)
    centre[-1] = 0.0  # the constant, the last column
    scale = np.sqrt(np.average((phi - centre) ** 2, axis=0, weights=w))
    scale = np.where(scale > 0, scale, 1.0)
    T = np.diag(1.0 / scale)
    T[-1, :-1] = -centre[:-1] / scale[:-1] / phi[:, -1].mean()
    z = phi @ T
    zw = z * w[:, None]
    normal = zw.T @ z
    # the rows kept (the last 2/(1 - mu)) can hold no motion, a log ending on a hold, while the
    # estimator, which remembers the rows before them, is well determined: no propagation on them
    with np.errstate(all="ignore"):
        if not (np.isfinite(normal).all() and np.linalg.cond(normal) < REQUANTISE_MAX_COND):
            return None
        dev = -(T @ np.linalg.solve(normal, zw.T @ d)).T   # (copies, p)
    if not np.isfinite(dev).all():
        return None
    cov = dev.T @ dev / REQUANTISE_COPIES
    if k < idx.size:
        # a memory longer than the rows re-quantised: the ratio of the effective
        # samples, the phase's (geometric sums, no array of its length) to these
        big = idx.size
        n_eff = (float(big) if mu >= 1.0 else
                 (1.0 - mu ** big) ** 2 / (1.0 - mu) ** 2 / ((1.0 - mu ** (2 * big)) / (1.0 - mu * mu)))
        cov *= (w.sum() ** 2 / (w * w).sum()) / n_eff
    return cov


def _cross_moment(rho: np.ndarray, other: np.ndarray, mu: float) -> np.ndarray:
    """``sum_k mu^(n-1-k) rho_k other_k^T``: times ``-P`` (the final covariance
    of the regression on ``rho``), ``d delta_final / d theta_other`` of a
    regression whose output is ``u - other theta_other`` (the contact
    estimate's dependence on the free-motion plant); it needs no run, so
    ``other`` need not be held during one."""
    k0 = _window_start(rho.shape[0], mu)
    n = rho.shape[0] - k0
    w = np.exp(math.log(mu) * np.arange(n - 1, -1, -1.0)) if mu < 1 else np.ones(n)
    return (rho[k0:] * w[:, None]).T @ other[k0:]


# --------------------------------------------------------------------------
# RFOB (Fig. 3) and contact detection


def rfob_estimate(time_s, position_m, current_a, *, thrust_n_per_a: float, mass_kg: float,
                  viscous_friction_n_s_per_m: float = 0.0, coulomb_friction_n: float = 0.0,
                  disturbance_n: float = 0.0, g_rfob_rad_s: float = 500.0,
                  gv_rad_s: float = TABLE_I.g_v_rad_s, coulomb_smoothing_m_per_s: float = 1e-3) -> np.ndarray:
    """RFOB estimate ``F_load_hat`` of Fig. 3 from a log, discretised as in
    :mod:`rfob_cli.simulation.run`.

    ``v_hat_k = e_v v_hat_{k-1} + (1 - e_v)(x_k - x_{k-1})/Ts``
    (pseudo-derivative ``g_v s/(s + g_v)``), ``q_k = e_R q_{k-1} + (1 - e_R)
    (K I_{k-1} + g_R M v_hat_{k-1})`` (ZOH low-pass ``g_R/(s + g_R)``) and
    ``F_load_hat_k = q_k - g_R M v_hat_k - k_vsc v_hat_k - k_clmb tanh(v_hat_k/v_s)
    - F_d``; filters start at rest (``v_hat = 0``, ``q`` at its steady state).
    """
    t = np.asarray(time_s, dtype=np.float64)
    x = np.asarray(position_m, dtype=np.float64)
    cur = np.asarray(current_a, dtype=np.float64)
    n = t.size
    ts = (t[-1] - t[0]) / (n - 1)
    ev = math.exp(-gv_rad_s * ts)
    er = math.exp(-g_rfob_rad_s * ts)
    from rfob_cli.simulation.kernel import recursive_filter_rows  # recursive_filter, in C

    # three arrays of the log's length, each step in place (the same operations,
    # in the same order, as the expressions in the comments: the same numbers)
    gm = g_rfob_rad_s * mass_kg
    vh = np.empty(n)
    vh[0] = 0.0
    np.subtract(x[1:], x[:-1], out=vh[1:])
    vh[1:] /= ts                                       # dx = diff(x)/Ts
    vh *= 1.0 - ev
    recursive_filter_rows(vh, ev, 0.0, out=vh)         # vh = filter((1 - e_v) dx)
    q = np.multiply(thrust_n_per_a, cur)
    tmp = np.multiply(gm, vh)
    q += tmp                                           # uin = K I + g_R M vh
    if n > 1:
        np.multiply(1.0 - er, q[:-1], out=tmp[1:])
        recursive_filter_rows(tmp[1:], er, q[0], out=q[1:])  # q[1:] = filter((1 - e_R) uin[:-1]); q[0] = uin[0]
    np.multiply(gm, vh, out=tmp)
    q -= tmp                                           # q - g_R M vh
    np.divide(vh, coulomb_smoothing_m_per_s, out=tmp)
    np.tanh(tmp, out=tmp)
    tmp *= coulomb_friction_n
    vh *= viscous_friction_n_s_per_m
    vh += tmp                                          # frc = k_vsc vh + k_clmb tanh(vh/v_s)
    q -= vh
    q -= disturbance_n
    return q


def _debounce(flag: np.ndarray, min_len: int) -> np.ndarray:
    """Merge runs shorter than ``min_len`` into their neighbours."""
    f = flag.copy()
    if min_len <= 1 or f.size == 0:
        return f
    for _ in range(3):
        change = np.flatnonzero(np.diff(f.astype(np.int8))) + 1
        starts = np.concatenate([[0], change])
        ends = np.concatenate([change, [f.size]])
        short = (ends - starts) < min_len
        if not short.any() or len(starts) == 1:
            break
        for a, b in zip(starts[short], ends[short]):
            f[a:b] = ~f[a]
    return f


def detect_contact(signal: np.ndarray, threshold_n: float | None, min_samples: int) -> tuple[np.ndarray, float]:
    """Contact where ``|signal| > threshold``.

    Default threshold: 10 % of the 99.9th percentile of ``|signal|`` (a
    contact force stands out of the free-motion level).  Runs shorter than
    ``min_samples`` are merged into their neighbours.

    Returns
    -------
    contact : ndarray of bool
    threshold : float
    """
    a = np.abs(np.asarray(signal, dtype=np.float64))
    thr = threshold_n if threshold_n is not None else 0.1 * float(np.percentile(a, 99.9))
    if not thr > 0:
        thr = math.inf
    return _debounce(a > thr, min_samples), float(thr)


# --------------------------------------------------------------------------
# identify


#: Smallest ratio of the contact level (5th percentile of ``|signal|`` over
#: the samples detected as contact) to the free level (99th percentile over
#: the free ones) for a detected phase split to count: clean logs give
#: 18-48 (noise-free, 1 um noise, the simulation), a log without contact
#: whose friction crosses the threshold 0.2.
PHASE_SEPARATION = 3.0


def _check_phases(log, signal, contact, threshold, source, opt, first_pass=False) -> str:
    """The detection rule in words; DataError when the split is ambiguous."""
    what = ("|force| (force column)" if source == "force" else
            "|F_load_hat| (the RFOB estimate with the nominal plant)" if first_pass else
            "|F_load_hat| (the RFOB estimate with the plant identified on the first pass's free samples)")
    how = ("--contact-threshold" if opt.contact_threshold_n is not None else
           "the larger of 10 % of its 99.9th percentile and 10 x its free-motion RMS"
           if source == "rfob" and not first_pass else "10 % of its 99.9th percentile")
    rule = (f"contact where {what} > {threshold:.4g} N ({how}), runs shorter than "
            f"{opt.min_phase_s:g} s merged")
    a = np.abs(signal)
    n_c = int(contact.sum())
    n_f = contact.size - n_c
    hint = ("give the phases: --phase-column CELL (a column of free/contact labels), --contact-after T "
            "(contact from time T s; T beyond the log's end: free motion only) or --contact-threshold N")
    where = f"{log.source}: contact detection ({rule})"
    if n_f < MIN_PHASE_SAMPLES or n_c < MIN_PHASE_SAMPLES:
        raise DataError(f"{where} is ambiguous: {n_f} free and {n_c} contact samples, each phase needs at "
                        f"least {MIN_PHASE_SAMPLES}; {hint}")
    free_level = float(np.percentile(a[~contact], 99))
    contact_level = float(np.percentile(a[contact], 5))
    ratio = contact_level / free_level if free_level > 0 else math.inf
    if not ratio >= PHASE_SEPARATION:
        raise DataError(f"{where} is ambiguous: the contact level (5th percentile {contact_level:.3g} N) is "
                        f"{ratio:.2g} x the free level (99th percentile {free_level:.3g} N), at least "
                        f"{PHASE_SEPARATION:g} needed; {hint}")
    return (f"{rule}; contact level (5th percentile) {contact_level:.3g} N = {ratio:.3g} x the free level "
            f"(99th percentile) {free_level:.3g} N (>= {PHASE_SEPARATION:g} required)")


def _phase_runs(log: MotionLog, contact: np.ndarray, most: int = 8) -> tuple[str, ...]:
    """``"free: lines 2-20013 (t = 0 to 2.0011 s)"`` per run of a phase."""
    change = np.flatnonzero(np.diff(contact.astype(np.int8))) + 1
    starts = np.concatenate([[0], change])
    ends = np.concatenate([change, [contact.size]])
    out = [f"{'contact' if contact[a] else 'free'}: lines {int(log.line_numbers[a])}-"
           f"{int(log.line_numbers[b - 1])} (t = {float(log.time_s[a]):.6g} to {float(log.time_s[b - 1]):.6g} s)"
           for a, b in zip(starts[:most], ends[:most])]
    if starts.size > most:
        out.append(f"... {starts.size - most} more runs")
    return tuple(out)


def _segments(mask: np.ndarray) -> list[tuple[int, int]]:
    """Maximal runs ``[a, b)`` of True."""
    m = np.concatenate([[False], mask, [False]]).astype(np.int8)
    d = np.diff(m)
    return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist()))


def _sigma_half_width(log: MotionLog, opt: IdentificationOptions) -> tuple[int, float, float, float]:
    """Half-width ``m`` of the velocity inside ``sigma``, the position noise
    estimated from the log, the velocity noise over ``v_s`` that ``sigma``
    is corrected for and the quantum of a lattice (module docstring,
    "Coulomb friction under noise")."""
    ts = log.sample_time_s
    n = log.position_m.size
    order = opt.coulomb_velocity_order
    m = sigma_half_width(opt.coulomb_velocity_window_s, ts, n)
    noise = position_noise_std(log.position_m)
    quantum = quantisation_step(log.position_m)
    # on a lattice with less noise than half a quantum the error is a
    # staircase, no random noise: nothing to correct for, averaged out only
    # over a wider window (module docstring, "Coulomb friction under noise")
    staircase = quantum > 0.0 and noise < 0.5 * quantum
    white = 0.0 if staircase else noise  # the random part of the error
    if quantum == 0.0 and noise > max(NOISE_FLOOR_M, 1e-9 * float(np.max(np.abs(log.position_m)))):
        # noise added after the quantiser hides the lattice from the steps;
        # the fourth differences then mix the staircase into the noise.  Its
        # quantum is at least 1.5 times their estimate (the noise detected is
        # below 0.41 q, the staircase adds at most ~q/sqrt(12)), the noise
        # about it at most their estimate (20 % for the trimming and chance)
        q, s = noisy_lattice(log.position_m, 1.5 * noise, 1.2 * noise, span=2 * m)
        if q > 0.0:
            quantum, noise, white, staircase = q, s, s, True
    if opt.coulomb_window_from_noise:
        m = noise_half_width(m, max(quantum, white) if staircase else noise, ts,
                             opt.coulomb_smoothing_m_per_s, n, order)
    ratio = 0.0
    if opt.coulomb_noise_correction and white > 0.0:
        ratio = velocity_noise_std(white, ts, m, order) / opt.coulomb_smoothing_m_per_s
    return m, noise, ratio, quantum


#: Window check of a widened ``sigma`` window (module docstring, "Coulomb
#: friction under noise"): the contact regression again with the window
#: ``WINDOW_CHECK_FACTOR`` times wider; an estimate that moves by more than
#: ``WINDOW_CHECK_SE`` standard errors and ``WINDOW_CHECK_REL`` of its value
#: is limited by the velocity resolution of ``sigma``, not converged.
WINDOW_CHECK_FACTOR = 1.5
WINDOW_CHECK_SE = 3.0
WINDOW_CHECK_REL = 0.1


def _check_window(log: MotionLog, opt: IdentificationOptions, m: int, noise: float,
                  quantum: float, ratio: float) -> tuple[int, float] | None:
    """Half-width and noise ratio of the window check (None: the window was
    not widened for noise, or cannot be widened further)."""
    ts = log.sample_time_s
    n = log.position_m.size
    base = sigma_half_width(opt.coulomb_velocity_window_s, ts, n)
    top = min(max(base, int(round(MAX_SIGMA_WINDOW_S / (2.0 * ts)))), max(1, (n - 1) // 2))
    m2 = min(top, int(math.ceil(WINDOW_CHECK_FACTOR * m)))
    if not (opt.coulomb_window_from_noise and m > base and m2 > m):
        return None
    ratio2 = (velocity_noise_std(noise, ts, m2, opt.coulomb_velocity_order) / opt.coulomb_smoothing_m_per_s
              if ratio > 0.0 else 0.0)
    return m2, ratio2


def _warmup_samples(opt: IdentificationOptions, sample_time_s: float, noisy: bool) -> int:
    """Rows at the start of each segment that the filter runs over but the
    regressions do not use: ``FILTER_WARMUP (n + 1)/lambda`` when the
    position is noisy, none otherwise (module docstring, "Signals and
    filters")."""
    if not noisy:
        return 0
    return int(math.ceil(FILTER_WARMUP * (opt.filter_order + 1) / (opt.filter_cutoff_rad_s * sample_time_s)))


def _raw_channels(log: MotionLog, opt: IdentificationOptions, m: int, a: int = 0,
                  b: int | None = None, noise_ratio: float = 0.0, sigma_only: bool = False):
    """u, x'', x', sigma, x, 1 at the samples ``a`` to ``b - 1`` (invalid at
    the log's ends); ``sigma_only``: the ``sigma`` column alone (1-D), the
    only one that depends on ``m`` and ``noise_ratio``.

    Computed on the rows ``a - 2m - 2`` to ``b + 2m + 1`` only (clipped to
    the log): every stencil of a row of ``[a, b)`` lies inside them, and the
    ends are the log's own or at least ``2m + 2`` rows away (the
    Savitzky-Golay stencil applies in both), so the values equal those of
    :func:`~rfob_cli.identification.regressors.channels` over the whole log
    exactly (same operations on the same numbers), without holding the
    whole log's six channels.
    """
    n = log.position_m.size
    b = n if b is None else b
    pad = 2 * m + 2
    a0, b0 = max(0, a - pad), min(n, b + pad)
    if sigma_only:
        raw = sigma_channel(log.position_m[a0:b0], log.sample_time_s, m, opt.coulomb_smoothing_m_per_s,
                            opt.coulomb_velocity_order, noise_ratio)
    else:
        raw = channels(log.position_m[a0:b0], log.current_a[a0:b0], log.sample_time_s,
                       opt.thrust_n_per_a, m, opt.coulomb_smoothing_m_per_s, opt.current_hold,
                       opt.coulomb_velocity_order, noise_ratio)
    return raw[a - a0:b - a0]


def _default_bounds(log: MotionLog, opt: IdentificationOptions):
    mmn = opt.nominal_mass_kg
    fmax = opt.thrust_n_per_a * float(np.max(np.abs(log.current_a)))
    fmax = fmax if fmax > 0 else 1.0
    ts = log.sample_time_s
    free = [opt.mass_bounds_kg or (0.1 * mmn, 10.0 * mmn),
            opt.viscous_bounds_n_s_per_m or (0.0, 10.0 * mmn * opt.gv_rad_s),
            opt.coulomb_bounds_n or (0.0, fmax),
            opt.disturbance_bounds_n or (-fmax, fmax)]
    dmax = (opt.damping_bounds_n_s_per_m or (0.0, 10.0 * mmn * opt.gv_rad_s))
    kmax = (opt.stiffness_bounds_n_per_m or (0.0, 100.0 * mmn * opt.gv_rad_s ** 2))
    vmax = float(np.max(np.abs(np.diff(log.position_m)))) / ts
    xmax = float(np.max(np.abs(log.position_m)))
    off = fmax + max(abs(dmax[0]), abs(dmax[1])) * vmax + max(abs(kmax[0]), abs(kmax[1])) * xmax
    contact = [dmax, kmax, opt.offset_bounds_n or (-off, off)]
    return np.array(free, dtype=np.float64), np.array(contact, dtype=np.float64)


def _phase_lines(log: MotionLog, idx: np.ndarray) -> str:
    if idx.size == 0:
        return "no rows"
    return f"lines {int(log.line_numbers[idx[0]])}-{int(log.line_numbers[idx[-1]])}"


def _check_excitation(log, phase, idx, phi, names, const_col):
    """DataError when a phase's regressors carry no information."""
    where = f"{log.source}: phase {phase} ({_phase_lines(log, idx)})"
    xs = log.position_m[idx]
    if float(np.ptp(xs)) == 0.0:
        raise DataError(f"{where}: column x is constant: no excitation, nothing to identify")
    c = phi.copy()
    mean = c.mean(axis=0)
    for j in range(c.shape[1]):
        if j == const_col:
            continue
        c[:, j] -= mean[j]
        s = math.sqrt(float(np.mean(c[:, j] ** 2)))
        if s == 0.0:
            raise DataError(f"{where}: regressor of {names[j]} is constant: no excitation "
                            f"(column x)")
        c[:, j] /= s
    info = c.T @ c / c.shape[0]
    if not np.isfinite(info).all():
        raise UndeterminedError(f"{where}: the regressors overflow (values near the float limits?); "
                                "nothing is reported")
    w, v = np.linalg.eigh(info)
    cond = float(w[-1] / w[0]) if w[0] > 0 else math.inf
    if not cond <= MAX_CONDITION:
        vec = np.abs(v[:, 0])
        involved = [names[j] for j in range(len(names)) if vec[j] > 0.2]
        raise DataError(f"{where}: no excitation: the regressors of {', '.join(involved)} are "
                        f"collinear (condition number {cond:.3g} > {MAX_CONDITION:g}); "
                        "excite the motion (column x)")
    return cond


def _determined(log, phase, idx, run, mu, spec, warnings):
    """UndeterminedError unless the RLS run is finite and its final
    information matrix regular; a warning for singular stretches before.

    NaN or inf would otherwise pass every later test (a NaN is never
    outside a tolerance band), and an estimate computed from a singular
    ``R_t`` is rounding noise however finite it looks.
    """
    where = f"{log.source}: phase {phase} ({_phase_lines(log, idx)}), forgetting factor {mu:g}"
    est = run.estimates
    finite = np.isfinite(est)
    if not finite.all():
        r = int(np.argmax(~finite.all(axis=1)))
        bad = [spec[i][1] for i in range(est.shape[1]) if not finite[r, i]]
        sing = np.flatnonzero(run.relative_pivot[:r + 1] < SINGULAR_PIVOT)
        why = ("the recursion overflowed (values near the float limits?)" if sing.size == 0 else
               f"the information matrix is singular to working precision from line "
               f"{int(log.line_numbers[idx[sing[0]]])} (the forgetting window holds too little "
               "excitation: use a forgetting factor closer to 1)")
        raise UndeterminedError(
            f"{where}: the estimate of {', '.join(bad)} is {float(est[r][~finite[r]][0])!r} from "
            f"line {int(log.line_numbers[idx[r]])} (t = {float(log.time_s[idx[r]]):.6g} s): "
            f"{why}; nothing is reported")
    for what, m in (("covariance", run.covariance), ("information matrix", run.information),
                    ("weighted second moment", run.information_squared)):
        if not np.isfinite(m).all():
            raise UndeterminedError(f"{where}: the {what} is not finite (the regressors overflow: "
                                    "values near the float limits?); nothing is reported")
    piv = run.relative_pivot
    sing = piv < SINGULAR_PIVOT
    if sing[-1]:
        n_eff = (1.0 + mu) / (1.0 - mu) if mu < 1 else float(idx.size)
        raise UndeterminedError(
            f"{where}: the last {n_eff:.3g} effective samples (the forgetting window) do not determine "
            f"the parameters: their information matrix is singular to working precision (relative "
            f"pivot {float(piv[-1]):.2g} < {SINGULAR_PIVOT:g}); use a forgetting factor closer to 1 "
            "(--forgetting) or a log whose motion excites every parameter to its end")
    if sing.any():
        k = int(np.argmax(sing))
        warnings.append(f"{phase}: the information matrix was singular at {int(sing.sum())} samples "
                        f"(first at line {int(log.line_numbers[idx[k]])}, t = "
                        f"{float(log.time_s[idx[k]]):.6g} s): the running estimates there are "
                        "undetermined (the forgetting window held too little excitation)")


def _window_data(rho: np.ndarray, y: np.ndarray, mu: float):
    """All that :func:`_phase_result` reads of a phase's regressors ``rho``
    and outputs ``y``: those of the forgetting window (:func:`_window_start`;
    copies, column-major as ``rho``) and the RMS of ``y`` and of each column
    of ``rho`` over all rows -- so that the phase's own arrays need not be
    held there (memory)."""
    y_rms = math.sqrt(float(np.mean(y * y)))
    # column by column, no (n, p) square: the same sums as np.mean(rho * rho, axis=0)
    # of the column-major regressors (each column's pairwise sum)
    col_rms = np.sqrt(np.array([np.mean(rho[:, j] * rho[:, j]) for j in range(rho.shape[1])]))
    k0 = _window_start(rho.shape[0], mu)
    return np.asfortranarray(rho[k0:]), y[k0:].copy() if k0 else y, y_rms, col_rms


def _phase_result(phase, spec, log, idx, run, window, mu, lo, hi, opt, cond, warnings,
                  extra_cov=None, check=None, staircase_cov=None):
    """The :class:`PhaseIdentification` of a run and its covariance, from
    the :func:`_window_data` of its regressors and outputs (plus
    ``extra_cov``, the propagated uncertainty of the free-motion plant for
    the contact phase; ``check``: ``(estimate, window_s, window2_s)`` of the
    window check; ``staircase_cov``: :func:`_requantised_covariance` of a
    staircase log, joined with the sandwich by :func:`_covariance_union`,
    and the window check's change then counted as an uncertainty)."""
    _determined(log, phase, idx, run, mu, spec, warnings)
    rho, y, y_rms, col_rms = window
    cov, rms = _covariance(run, rho, y, mu)  # the window's rows: all that it reads
    if staircase_cov is not None:
        cov = _covariance_union(cov, staircase_cov)
    if extra_cov is not None:
        cov = cov + extra_cov
    se = np.sqrt(np.maximum(np.diag(cov), 0.0))
    if not (np.isfinite(se).all() and math.isfinite(rms)):
        bad = [spec[i][1] for i in range(se.size) if not math.isfinite(se[i])] or ["the residual"]
        raise UndeterminedError(
            f"{log.source}: phase {phase} ({_phase_lines(log, idx)}), forgetting factor {mu:g}: the "
            f"standard error of {', '.join(bad)} is not finite (residual RMS {rms!r}): the covariance "
            "overflows (values near the float limits?); nothing is reported")
    final = run.estimates[-1]
    with np.errstate(divide="ignore"):
        scale = np.where(col_rms > 0, y_rms / np.where(col_rms > 0, col_rms, 1.0), 0.0)
    tol = opt.convergence_rtol * np.maximum(np.abs(final), scale)
    tconv = convergence_times(log.time_s, run.estimates, tol, rows=idx)
    t_start, t_end = float(log.time_s[idx[0]]), float(log.time_s[idx[-1]])
    params = []
    # a parameter is determined when its standard error is below the
    # larger of its size and the change that moves the predicted force by
    # its whole RMS (scale): beyond that the data say nothing about it, and
    # a flat estimate trace is the forgetting prior, not convergence
    determined = se <= np.maximum(np.abs(final), scale)
    # a phase shorter than the hold cannot show convergence: say that, not
    # "did not converge" for every parameter
    too_short = t_end - t_start < opt.convergence_hold_s
    if too_short:
        warnings.append(f"{phase}: phase too short: {t_end - t_start:.4g} s of usable samples "
                        f"({_phase_lines(log, idx)}), an estimate must stay in its band for "
                        f"{opt.convergence_hold_s:g} s to count as converged")
    limited = np.zeros(len(spec), dtype=bool)
    if check is not None:
        # D_env and K_env against their size, the offset (often near 0)
        # against the change that moves the force by its RMS as well
        shift = np.abs(np.asarray(check[0]) - final)
        ref = np.abs(final)
        ref[-1] = max(ref[-1], scale[-1])
        limited = (shift > WINDOW_CHECK_SE * se) & (shift > WINDOW_CHECK_REL * ref)
    se_check = se
    with_bias = check is not None and staircase_cov is not None
    if with_bias:
        # a staircase is deterministic: the change with the wider window is the
        # window's bias, not noise the standard error holds -- counted in the
        # reported standard error (and said); "determined" and "limited" are
        # judged on the standard error without it
        d = np.asarray(check[0]) - final
        cov = cov + np.outer(d, d)
        se = np.sqrt(np.maximum(np.diag(cov), 0.0))
        if not np.isfinite(se).all():
            bad = [spec[i][1] for i in range(se.size) if not math.isfinite(se[i])]
            raise UndeterminedError(
                f"{log.source}: phase {phase} ({_phase_lines(log, idx)}): the velocity window's change of "
                f"{', '.join(bad)} is not finite; nothing is reported")
        warnings.append(f"{phase}: a staircase log: the standard errors include the change of the estimates "
                        "with a wider velocity window inside tanh(x'/v_s) (a bias, not noise)")
    for i, (name, sym, unit) in enumerate(spec):
        conv = bool(math.isfinite(tconv[i]) and t_end - tconv[i] >= opt.convergence_hold_s
                    and determined[i] and not limited[i])
        if limited[i]:
            warnings.append(
                f"{phase}: {sym} depends on the velocity window inside tanh(x'/v_s): {final[i]:.4g} {unit} with "
                f"{1e3 * check[1]:.3g} ms, {check[0][i]:.4g} {unit} with {1e3 * check[2]:.3g} ms "
                f"({100 * abs(check[0][i] / final[i] - 1) if final[i] else math.inf:.3g} %, "
                f"{abs(check[0][i] - final[i]) / se_check[i] if se_check[i] > 0 else math.inf:.3g} standard "
                "errors): the "
                "Coulomb regressor does not resolve the motion near reversals at this noise ("
                + ("a bias, included in the standard error on this staircase log" if with_bias else
                   "a bias the standard error does not include") + "); not converged")
        at_b = bool(final[i] <= lo[i] or final[i] >= hi[i])
        params.append(ParameterEstimate(
            name=name, symbol=sym, unit=unit, value=float(final[i]), std_error=float(se[i]),
            converged=conv, convergence_time_s=float(tconv[i]) if conv else math.nan,
            tolerance=float(tol[i]), lower_bound=float(lo[i]), upper_bound=float(hi[i]),
            at_bound=at_b, projection_events=int(run.events[:, i].sum())))
        if not determined[i]:
            warnings.append(f"{phase}: {sym} is not determined by the data: standard error "
                            f"{se_check[i]:.3g} {unit} > max(|value|, {scale[i]:.3g} {unit})")
        elif too_short or limited[i]:
            pass  # said once for the phase, or above, not as "did not converge"
        elif not conv:
            warnings.append(f"{phase}: {sym} did not converge (band +-{tol[i]:.3g} {unit} "
                            f"for {opt.convergence_hold_s:g} s)")
        if at_b:
            warnings.append(f"{phase}: {sym} = {final[i]:.6g} {unit} is on its bound "
                            f"[{lo[i]:.6g}, {hi[i]:.6g}]")
    return PhaseIdentification(phase=phase, parameters=tuple(params), n_samples=int(idx.size),
                               start_time_s=t_start, end_time_s=t_end,
                               forgetting_factor=mu, residual_rms_n=rms, output_rms_n=y_rms,
                               condition_number=cond), cov


def identify(log: MotionLog, options: IdentificationOptions | None = None) -> IdentificationResult:
    """Identify the plant (free motion) and the environment (contact).

    Parameters
    ----------
    log : MotionLog
        From :func:`rfob_cli.identification.logs.read_log` or
        :func:`rfob_cli.identification.logs.log_from_arrays`.
    options : IdentificationOptions, optional
        Defaults: Table I/II values, see :class:`IdentificationOptions`.

    Returns
    -------
    IdentificationResult

    Raises
    ------
    DataError
        A phase has fewer than :data:`MIN_PHASE_SAMPLES` usable samples or no
        excitation (the message names the phase, its lines and the column).
    ParameterError
        An initial estimate lies outside its bounds.
    UndeterminedError
        An estimate, covariance, standard error or residual is not finite,
        or the information matrix at the end of a phase is singular to
        working precision (the message names the phase and the forgetting
        factor); never a NaN reported as converged.

    Examples
    --------
    >>> import sys, numpy as np
    >>> from rfob_cli import IdentificationOptions, identify, log_from_arrays
    >>> t = np.arange(20000) * 1e-4
    >>> x = 5e-3 * np.sin(2 * np.pi * t) + 1e-3 * np.sin(2 * np.pi * 3.7 * t)
    >>> a = -5e-3 * (2 * np.pi) ** 2 * np.sin(2 * np.pi * t) - 1e-3 * (2 * np.pi * 3.7) ** 2 * np.sin(2 * np.pi * 3.7 * t)
    >>> log = log_from_arrays(t, x, 0.025 * a / 0.5, contact=np.zeros(t.size, bool))
    >>> res = identify(log, IdentificationOptions(current_hold='sampled'))
    >>> round(res.free['mass'].value, 6)
    0.025
    """
    opt = IdentificationOptions() if options is None else options
    # overflow and 0/0 are not warnings to print: every estimate, covariance
    # and residual is checked (_determined, _phase_result) and a non-finite
    # one is an UndeterminedError naming the phase
    with np.errstate(over="ignore", invalid="ignore", divide="ignore", under="ignore"):
        return _identify(log, opt)


def _identify(log: MotionLog, opt: IdentificationOptions) -> IdentificationResult:
    """:func:`identify` with validated options."""
    n = log.n_samples
    ts = log.sample_time_s
    t = log.time_s
    warnings: list[str] = []
    m_sigma, noise_x, sigma_ratio, quantum = _sigma_half_width(log, opt)
    # noise above 0.1 nm (and the rounding of the position): not a smooth
    # closed-form or simulated log, whose fourth differences are ~1e-11 m
    noisy = max(noise_x, quantum) > max(NOISE_FLOOR_M, 1e-9 * float(np.max(np.abs(log.position_m))))
    # a staircase: a lattice with less noise than half a quantum (its error
    # is not white: "Convergence and uncertainty")
    staircase = quantum > 0.0 and noise_x < 0.5 * quantum

    warm = _warmup_samples(opt, ts, noisy)
    lo_f_hi, lo_c_hi = _default_bounds(log, opt)
    min_len = max(1, int(round(opt.min_phase_s / ts)))
    nominal = (opt.nominal_mass_kg, 0.0, 0.0, 0.0)

    def rfob(plant):
        return rfob_estimate(t, log.position_m, log.current_a, thrust_n_per_a=opt.thrust_n_per_a,
                             mass_kg=plant[0], viscous_friction_n_s_per_m=plant[1],
                             coulomb_friction_n=plant[2], disturbance_n=plant[3],
                             g_rfob_rad_s=opt.g_rfob_rad_s, gv_rad_s=opt.gv_rad_s,
                             coulomb_smoothing_m_per_s=opt.coulomb_smoothing_m_per_s)

    threshold = None
    signal = None
    if opt.contact_after_s is not None:
        contact = t >= opt.contact_after_s
        source = "time"
    elif log.contact is not None:
        contact = log.contact.astype(bool)  # a copy: the traces do not change with the caller's log
        source = "column"
    elif log.force_n is not None:
        signal = log.force_n
        contact, threshold = detect_contact(signal, opt.contact_threshold_n, min_len)
        source = "force"
    else:
        signal = rfob(nominal)
        contact, threshold = detect_contact(signal, opt.contact_threshold_n, min_len)
        source = "rfob"
        if int((~contact).sum()) < MIN_PHASE_SAMPLES:  # no plant to refine the detection with
            _check_phases(log, signal, contact, threshold, source, opt, first_pass=True)

    def usable_masks(contact):
        # a sample is unusable when its difference stencil (+-m) reaches
        # into the other phase, or within the guard around a change
        guard = np.zeros(n, dtype=bool)
        change = np.flatnonzero(np.diff(contact.astype(np.int8))) + 1
        g = max(m_sigma, int(round(opt.transition_guard_s / ts)))
        for c in change:
            guard[max(0, c - g):c + g] = True
        ok = ~guard
        ok[0] = ok[-1] = False
        return ok & ~contact, ok & contact

    def filtered(mask, phase, m=None, ratio=None, sigma_only=False):
        """The filtered channels at the rows of ``mask`` (each segment's
        filter started at rest) that the regression uses and those rows
        (the warm-up of each segment left out); ``sigma`` of half-width
        ``m`` and noise ratio ``ratio`` (default: those chosen), alone with
        ``sigma_only``."""
        m = m_sigma if m is None else m
        ratio = sigma_ratio if ratio is None else ratio
        from rfob_cli.simulation.kernel import lowpass_block_rows  # C, numpy fallback

        # the rows each segment's regression uses: after its filter's warm-up (at most half of a short segment)
        segs = [(a, b, min(warm, (b - a) // 2)) for a, b in _segments(mask)]
        idx = np.concatenate([np.arange(a + s, b, dtype=np.intp) for a, b, s in segs])
        if idx.size < MIN_PHASE_SAMPLES:
            raise DataError(f"{log.source}: phase {phase} ({_phase_lines(log, np.flatnonzero(mask))}): too few "
                            f"samples: {idx.size} usable after the filter warm-up of {warm * ts:g} s per "
                            f"segment, at least {MIN_PHASE_SAMPLES} needed")
        out = None if len(segs) == 1 else np.empty((idx.size,) if sigma_only else (idx.size, len(CHANNELS)))
        pos = 0
        for a, b, s in segs:
            # filtered in place (the filter reads each value before it writes it); one
            # segment's rows are used where they are, no second array of the channels
            raw = _raw_channels(log, opt, m, a, b, ratio, sigma_only)
            lowpass_block_rows(raw, opt.filter_cutoff_rad_s, ts, opt.filter_order, out=raw)
            if out is None:
                out = raw[s:]
            else:
                out[pos:pos + b - a - s] = raw[s:]
                pos += b - a - s
            del raw
        return out, idx

    def run_free(mask):
        idx = np.flatnonzero(mask)
        if idx.size == 0:
            return None
        if idx.size < MIN_PHASE_SAMPLES:
            raise DataError(f"{log.source}: phase free ({_phase_lines(log, idx)}): too few samples: "
                            f"{idx.size} usable, at least {MIN_PHASE_SAMPLES} needed")
        fs, idx = filtered(mask, "free")
        phi = fs[:, [1, 2, 3, 5]]
        yv = fs[:, 0].copy()
        del fs  # only phi and yv are needed (memory)
        cond = _check_excitation(log, "free", idx, phi, [s for _, s, _ in FREE_PARAMETERS], 3)
        lo, hi = lo_f_hi[:, 0], lo_f_hi[:, 1]
        th0 = np.array(opt.initial_free if opt.initial_free is not None else nominal)
        if opt.initial_free is None:
            th0 = np.minimum(np.maximum(th0, lo), hi)
        elif np.any(th0 < lo) or np.any(th0 > hi):
            raise ParameterError("initial_free", f"{tuple(th0)} is outside the bounds "
                                 f"{[tuple(b) for b in lo_f_hi]}")
        run = recursive_least_squares(phi, yv, forgetting=opt.forgetting_free, lower=lo, upper=hi,
                                      initial=th0, projection=opt.projection,
                                      initial_covariance=opt.initial_covariance,
                                      constant_column=3)
        return idx, phi, yv, run, cond

    free_mask, contact_mask = usable_masks(contact)
    fr = run_free(free_mask)
    if source == "rfob" and fr is not None:
        # second pass: detect again with the RFOB of the identified plant
        plant1 = tuple(fr[3].estimates[-1])
        sig2 = rfob(plant1)
        thr2 = threshold
        if opt.contact_threshold_n is None:
            rms_free = math.sqrt(float(np.mean(sig2[free_mask] ** 2)))
            thr2 = max(0.1 * float(np.percentile(np.abs(sig2), 99.9)), 10.0 * rms_free)
        contact2, threshold = detect_contact(sig2, thr2, min_len)
        signal = sig2
        if not np.array_equal(contact2, contact):
            contact = contact2
            free_mask, contact_mask = usable_masks(contact)
            fr = None  # the first pass's regression, not held during the second (memory)
            fr = run_free(free_mask)
        del sig2, contact2
    phase_rule = "phase column" if source == "column" else (
        f"contact from t >= {opt.contact_after_s:g} s (--contact-after)" if source == "time" else
        _check_phases(log, signal, contact, threshold, source, opt))
    signal = None  # an RFOB estimate of the log's length, not needed any more (memory)
    phase_runs = _phase_runs(log, contact)
    free_res = None
    free_cov = None
    free_trace = None
    if fr is None:
        plant = nominal
        warnings.append("no free-motion samples: the RFOB uses the nominal plant "
                        f"(M = {opt.nominal_mass_kg:g} kg, no friction)")
    else:
        idx, phi, yv, run, cond = fr
        fr = None  # the filtered channels are not needed any more (memory)
        stair = (_requantised_covariance(log, opt, free_mask, idx, phi, opt.forgetting_free, quantum, m_sigma,
                                         sigma_ratio, warm, (*run.estimates[-1][:3], 0.0))
                 if staircase else None)
        if staircase and stair is None:
            warnings.append(_NOT_PROPAGATED.format(phase="free"))
        window = _window_data(phi, yv, opt.forgetting_free)
        del phi, yv  # the window's rows are all that is read of them now (memory)
        free_res, free_cov = _phase_result("free", FREE_PARAMETERS, log, idx, run, window,
                                           opt.forgetting_free, lo_f_hi[:, 0], lo_f_hi[:, 1], opt,
                                           cond, warnings, staircase_cov=stair)
        plant = tuple(float(v) for v in run.estimates[-1])
        free_trace = (idx, run.estimates)
        del window, run  # of the run only its running estimates are kept, for the traces (memory)

    contact_res = None
    contact_trace = None
    cidx = np.flatnonzero(contact_mask)
    if cidx.size:
        if cidx.size < MIN_PHASE_SAMPLES:
            raise DataError(f"{log.source}: phase contact ({_phase_lines(log, cidx)}): too few "
                            f"samples: {cidx.size} usable, at least {MIN_PHASE_SAMPLES} needed")
        fs, cidx = filtered(contact_mask, "contact")
        pl = np.asarray(plant)
        phinc = fs[:, [1, 2, 3, 5]]
        yc = fs[:, 0] - phinc @ pl
        phic = fs[:, [2, 4, 5]]
        win2 = _check_window(log, opt, m_sigma, noise_x, quantum, sigma_ratio)
        u = fs[:, 0].copy() if win2 is not None else None
        del fs  # only phic, phinc and yc are needed (and u for the window check; memory)
        # the plant's own uncertainty, carried into contact with it (the moment
        # taken here, so that phinc is not held during the regressions)
        moment = None if free_cov is None else _cross_moment(phic, phinc, opt.forgetting_contact)
        y2 = None
        if win2 is not None:
            # the window check: the same regression with a wider window inside sigma.  Only
            # sigma depends on the window: the regressors are phic's, the output differs
            phinc[:, 2] = filtered(contact_mask, "contact", *win2, sigma_only=True)[0]
            y2 = u - phinc @ pl
        del phinc, u
        cond = _check_excitation(log, "contact", cidx, phic,
                                 [s for _, s, _ in CONTACT_PARAMETERS], 2)
        lo, hi = lo_c_hi[:, 0], lo_c_hi[:, 1]
        th0 = np.array(opt.initial_contact if opt.initial_contact is not None else (0.0, 0.0, 0.0))
        if opt.initial_contact is None:
            th0 = np.minimum(np.maximum(th0, lo), hi)
        elif np.any(th0 < lo) or np.any(th0 > hi):
            raise ParameterError("initial_contact", f"{tuple(th0)} is outside the bounds "
                                 f"{[tuple(b) for b in lo_c_hi]}")
        check = None
        if y2 is not None:  # run first, one regression's trajectories held at a time (memory)
            run2 = recursive_least_squares(phic, y2, forgetting=opt.forgetting_contact, lower=lo, upper=hi,
                                           initial=th0, projection=opt.projection,
                                           initial_covariance=opt.initial_covariance, constant_column=2)
            check = (run2.estimates[-1].copy(), 2.0 * m_sigma * ts, 2.0 * win2[0] * ts)
            del run2, y2
        crun = recursive_least_squares(phic, yc, forgetting=opt.forgetting_contact, lower=lo,
                                       upper=hi, initial=th0, projection=opt.projection,
                                       initial_covariance=opt.initial_covariance,
                                       constant_column=2)
        extra = None
        if moment is not None:
            jac = -crun.covariance @ moment
            extra = jac @ free_cov @ jac.T
        stair = None
        if staircase:
            env = crun.estimates[-1]
            stair = _requantised_covariance(log, opt, contact_mask, cidx, phic, opt.forgetting_contact, quantum,
                                            m_sigma, sigma_ratio, warm, (pl[0], pl[1] + env[0], pl[2], env[1]))
            if stair is None:
                warnings.append(_NOT_PROPAGATED.format(phase="contact"))
        window = _window_data(phic, yc, opt.forgetting_contact)
        del phic, yc  # the window's rows are all that is read of them now (memory)
        contact_res, _ = _phase_result("contact", CONTACT_PARAMETERS, log, cidx, crun, window,
                                       opt.forgetting_contact, lo, hi, opt, cond, warnings,
                                       extra, check, stair)
        contact_trace = (cidx, crun.estimates)
        del window, crun  # of the run only its running estimates are kept, for the traces (memory)
    else:
        warnings.append("no contact samples: the environment is not identified")
    fhat = rfob(plant)
    if not np.isfinite(fhat).all():
        r = int(np.argmax(~np.isfinite(fhat)))
        raise UndeterminedError(f"{log.where(r)}: the RFOB estimate with the identified plant is not "
                                "finite (values near the float limits?); nothing is reported")
    traces = _Traces(t, contact, free_trace, contact_trace, fhat, log.force_n)
    err_rms = err_max = None
    if log.force_n is not None:
        if contact.any():
            d = fhat[contact] - log.force_n[contact]
            err_rms = math.sqrt(float(np.mean(d * d)))
            err_max = float(np.max(np.abs(d)))
    design_inputs = _design_inputs(free_res, contact_res, plant, opt, warnings)
    return IdentificationResult(
        free=free_res, contact=contact_res, plant_used=tuple(float(v) for v in plant),
        phase_source=source, contact_threshold_n=threshold, phase_rule=phase_rule, phase_runs=phase_runs,
        contact_samples=int(contact.sum()), free_samples=int((~contact).sum()),
        rfob_error_rms_n=err_rms, rfob_error_max_n=err_max, design_inputs=design_inputs,
        sample_time_s=ts, options=opt, traces=traces, warnings=tuple(warnings),
        units="physical" if opt.thrust_calibrated else "nominal", units_note=_units_note(opt),
        log_columns=tuple(c.describe() for c in log.columns),
        position_noise_m=noise_x, coulomb_velocity_window_used_s=2.0 * m_sigma * ts,
        coulomb_velocity_noise_ratio=sigma_ratio, position_quantum_m=quantum,
        filter_warmup_s=warm * ts)


def _units_note(opt: IdentificationOptions) -> str:
    """What the estimates are in (module docstring, "Units of the estimates")."""
    k = f"K_Fn = {opt.thrust_n_per_a:g} N/A"
    if opt.thrust_calibrated:
        return f"physical values ({k} given as the motor's measured K_F)"
    return (f"in units of the nominal thrust {k}: physical value = estimate * K_F/K_Fn (the design on "
            "them needs no conversion); physical only if K_F = K_Fn (--calibrated-thrust)")


TRACE_NAMES = {"mass": "mass_kg", "viscous_friction": "viscous_friction_n_s_per_m",
                "coulomb_friction": "coulomb_friction_n", "disturbance": "disturbance_n",
                "damping": "damping_n_s_per_m", "stiffness": "stiffness_n_per_m",
                "offset": "offset_n"}


class _Traces(Mapping):
    """:attr:`IdentificationResult.traces`: the per-sample columns, each
    formed when it is first read (a 2e6-row log's eleven columns are 180
    MB that only ``--csv`` and ``--plot`` read; kept: the phases' running
    estimates at their own samples)."""

    def __init__(self, t, contact, free, contact_run, fhat, force):
        self._n = t.size
        self._cache: dict[str, np.ndarray] = {}
        self._make = {"t_s": lambda: t, "contact": lambda: contact.astype(np.float64)}
        for spec, data in ((FREE_PARAMETERS, free), (CONTACT_PARAMETERS, contact_run)):
            for i, (name, _, _) in enumerate(spec):
                self._make[TRACE_NAMES[name]] = (lambda i=i, data=data: self._held(data, i))
        self._make["used"] = lambda: self._used(free, contact_run)
        self._make["force_load_hat_n"] = lambda: fhat
        if force is not None:
            self._make["force_n"] = lambda: force

    def _held(self, data, i):
        """Running estimate ``i`` held between a phase's samples (nan before)."""
        col = np.full(self._n, math.nan)
        if data is not None:
            idx, est = data
            pos = np.full(self._n, -1, dtype=np.int64)
            pos[idx] = np.arange(idx.size)
            np.maximum.accumulate(pos, out=pos)
            ok = pos >= 0
            col[ok] = est[pos[ok], i]
        return col

    def _used(self, *phases):
        used = np.zeros(self._n)
        for data in phases:
            if data is not None:
                used[data[0]] = 1.0
        return used

    def __getitem__(self, key: str) -> np.ndarray:
        if key not in self._cache:
            self._cache[key] = self._make[key]()
        return self._cache[key]

    def __iter__(self):
        return iter(self._make)

    def __len__(self) -> int:
        return len(self._make)


def _design_inputs(free_res, contact_res, plant, opt, warnings):
    """DesignInputs implied by the estimates (None when no environment)."""
    if contact_res is None:
        return None
    d = contact_res["damping"]
    k = contact_res["stiffness"]

    mass = plant[0]
    # significant: statistically (> 3 standard errors) and for the design
    # (D/M and K/M are compared with g_v and g_v^2 in (16), (27), (35))
    has_d = d.value > 3.0 * d.std_error and d.value > 1e-3 * abs(mass) * opt.gv_rad_s
    has_k = k.value > 3.0 * k.std_error and k.value > 1e-6 * abs(mass) * opt.gv_rad_s ** 2
    if not (has_d or has_k):
        warnings.append("neither D_env nor K_env is significant: no design")
        return None
    env = "stiff-damping" if has_d and has_k else ("damping" if has_d else "stiff")
    if not mass > 0:
        warnings.append("identified mass is not positive: no design")
        return None
    from rfob_cli.synthesis.rules import make_inputs  # lazy: keep start-up light

    kw = {}
    if has_d:
        kw["d_env"] = d.value
    if has_k:
        kw["k_env"] = k.value
    return make_inputs(env, mass=mass, thrust=opt.thrust_n_per_a, gv=opt.gv_rad_s,
                       alpha=opt.alpha, **kw)
