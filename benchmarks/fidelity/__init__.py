"""Benchmark the fidelity ladder: run time against error, scaling, floors, the targets, memory.

Run from the repository root (not part of the installed package):

    python -m benchmarks.fidelity [--quick] [--out docs/benchmarks.md] [--calibration torchladar/calibration.csv]
                                  [--threads 1,2] [--no-baseline]
    python -m benchmarks.fidelity --memory --pulses 100000 [--out docs/benchmarks.md]
    python -m benchmarks.fidelity --render benchmarks/results/bench.json [--out docs/benchmarks.md]

The modules: :mod:`~benchmarks.fidelity.plan` (what a run measures, composing and running a
configuration), :mod:`~benchmarks.fidelity.errors` (the grid: errors against passband, float32
against float64, the sigma check), :mod:`~benchmarks.fidelity.timing` (interleaved timing rounds,
floors, the NumPy baseline), :mod:`~benchmarks.fidelity.scaling`,
:mod:`~benchmarks.fidelity.calibration` (the table ``auto`` reads, and ``auto`` on the default
scene), :mod:`~benchmarks.fidelity.targets`, :mod:`~benchmarks.fidelity.report` (Markdown, CSV,
JSON), :mod:`~benchmarks.fidelity.figures`, :mod:`~benchmarks.fidelity.memory` (``--memory``) and
:mod:`~benchmarks.fidelity.cli` (the command line); the machine and its load:
:mod:`benchmarks.machine`.

One process measures, on a fixed grid of scenes, every level of the ladder (``passband``,
``if``, ``baseband``, ``rician``, ``beat``, ``budget``; :mod:`torchladar.levels`) against ``passband``;
``rician`` for the envelope receiver only (it refuses the I/Q receiver, for which ``beat`` is exact:
the (iq, rician) pair is measured, timed, tabulated and calibrated nowhere,
:data:`~benchmarks.fidelity.plan.ONLY_FOR`):

* **grid**: both receivers (``envelope``, ``iq``) x input powers (default -95, -84, -72, -59,
  -50 dBm: a photodiode CNR (:func:`torchladar.levels.auto.scene_cnr_db`) of about -31, -20,
  -8, +5, +14 dB, i.e. far below, below, near, above and far above the envelope detector's
  threshold) x 1 and 10 pulses; everything else is ``torchladar/conf/config.yaml``'s default scene.
* **error against passband** on the same scene, each with its Monte Carlo (MC) standard
  uncertainty ``sigma``: output-SNR difference [dB] (the delta method on the per-trial signal
  power ``|Y_i[k_t]|**2`` and noise level, the estimator of
  :func:`torchladar.estimation.output_snr`), range-RMSE ratio (delta method on the per-trial
  squared errors) and detection-probability difference (binomial).
  ``passband`` and ``if`` draw the same noise for a seed (the same in-band DFT bins), so their
  comparison is paired (per-trial covariances); ``baseband``, ``rician`` and ``beat`` run on other
  seeds, so they are independent of the passband run and their variances add (``rician``'s pilot
  adds a Monte Carlo error of its noise level common to a run's trials, which the sigma does not
  hold; the sigma check reports it); ``budget`` has no MC
  uncertainty (passband's alone counts). An error with ``|error| < 2*sigma`` is reported as
  *within MC*. The sigmas are checked against the scatter over seeds (``sigma_check``).
* **float32 against float64** per level on the same seed: the normals are drawn in float32 in
  both (:mod:`torchladar.rng`), so the difference is pure arithmetic precision.
* **run time** per pulse (``trials x pulses``; the whole run including building the
  simulator, divided by trials x pulses), interleaved rounds of all levels, the levels'
  floors and the NumPy/SciPy float64 baseline (``benchmarks/numpy_baseline.py``, envelope
  receiver only: the baseline has no I/Q chain) in one process; median and minimum over the
  rounds. The machine may be shared: before each sample the script waits briefly for other
  processes to go quiet (from /proc/stat) and marks samples during which they used more than
  ``--busy-limit`` cores as contended; the summaries use the uncontended samples where a case
  has at least 3. Each level is timed on an ensemble that amortises its once-per-scene work
  (default: passband/if 32 x 1 and 4 x 10, baseband 256 x 1 and 16 x 10, beat and rician 1024 x 1
  and 1024 x 10, budget 32 x 1 and 32 x 10 trials x pulses). The beat level folds N pulses into one
  noise draw of 1/N the variance when no per-pulse taps are requested, so its time per pulse
  falls with the pulse count; ``rician`` draws the same way after its once-per-scene work (the
  exact mean and the noise profile: a closed form, or a pilot of baseband pulses).
* **throughput**: time samples per second at the level's own rate, a *sample* being one time
  sample of one pulse of one trial of the signal the level simulates (passband/if: the real
  photocurrent at 10 GS/s, 400 000 per 40 us pulse; baseband: the complex envelope at 1.25 GS/s,
  50 000; beat and rician: the beat signal at 2(K+1)/T, 858), counted for every pulse even where the beat
  level folds them; and the passband-equivalent rate (400 000 samples per pulse for all).
* **floors**: the random numbers and FFTs a level's plan cannot avoid, timed as bare torch
  calls of the same shapes and dtypes (``floor``: one ``torch.randn`` for the whole ensemble;
  ``floor_streams``: the same with the package's per-trial generators,
  :func:`torchladar.rng.randn_per_trial`), and each level's time over its floor; ``rician``'s
  floor is ``beat``'s (the same draw and FFT).
* **scaling** (envelope receiver, float32): time against trials (pulses = 1), against pulses
  (trials = 1), and per pulse against samples per pulse (``system.pulse_length_s`` 10, 20, 40,
  80 us, ``system.pri_s`` = max(100 us, 2T), and ``scene.gate_m`` = ``scene.range_m`` - 100 m x
  T/40 us, which keeps the beat at 4.33 MHz inside the range window) for passband, baseband,
  beat; "linear in trials x pulses from 16 up" is an affine fit over the points with
  trials x pulses >= 16 (largest relative residual).
* **auto** on the default scene (``python -m torchladar``: 600 km, the link budget's power,
  envelope receiver, 8 trials x 10 pulses): the level it picks with the calibration just
  written, its speed-up over passband (interleaved), and its error against passband on the grid's
  ensembles (the default run's 8 trials resolve none), in dB with its sigma where both runs show a
  significant signal and in linear SNR always; and what auto picks on each grid scene
  (:func:`torchladar.levels.auto.choose` with the new table, checked against
  :func:`~torchladar.levels.auto.resolve_fidelity` with the table the package ships).

Outputs: ``benchmarks/results/bench.json`` (everything, every timing sample) and ``bench.csv``
(long format: kind, detector, level, dtype, power, CNR, pulses, trials, x, metric, value, sigma),
the sections "## Fidelity ladder: run time against error", "## Scaling", "## Floors" and
"## Targets" of ``--out`` (other sections are kept), ``docs/figures/pareto.png`` and
``docs/figures/scaling.png`` (next to ``--out``), and ``--calibration``: the compact table
:mod:`torchladar.levels.auto` reads (``torchladar/calibration.csv``: a ``# key: value`` header
naming the command, date, commit, grid and rule, then one row per detector x level x grid CNR x
pulses (the levels but passband; rician for the envelope receiver only) with the five columns
``auto`` uses: ``detector``, ``fidelity``, ``cnr_db``,
``snr_error_db`` = level minus passband, ``snr_error_sigma_db``). The full table (also
``input_power_dbm``, ``pulses``, ``measurable``, the SNRs, ``range_rmse_ratio``, ``pd_diff``,
``relative_cost`` = time per pulse over passband's, the trials, ``generated_by``) is the
``calibration`` entry of ``bench.json``. ``auto`` qualifies a level that is not exact by
construction in a scene's domain by the worse bound ``|error| + 2 sigma`` of the two calibrated CNRs
that bracket the scene's (every row of each, ``pulses`` not looked at, never extrapolated); for a
level exact by construction there (:data:`torchladar.levels.auto.EXACT`: ``rician``, ``baseband``
and ``if`` for the envelope receiver) its rows can only veto it, with an error both beyond 2 sigma
and beyond ``sim.tolerance_db``. Rows of the same (detector, level, CNR) are written worst bound
first. Where the error cannot be measured (passband or the level shows no significant signal:
S - N under 2 standard errors, or S <= N), the row has ``"measurable": false`` and
``snr_error_sigma_db`` = 99 dB, so that ``auto`` never picks the level there by it, nor does the row
veto an exact level.

``--quick``: a ~1 minute smoke run on a small grid (-72 dBm, 1 pulse, few trials, 2 rounds);
it writes ``benchmarks/results/bench_quick.{json,csv}`` and touches the docs and the
calibration only where ``--out``/``--calibration`` are given.

``--threads``: the torch thread counts timed (default 1 and torch's default; the first one is
used for the tables, the calibration's ``relative_cost`` and the scaling curves). On a shared
2-core machine a second thread stalls at every parallel region while another process holds a
core, so the 1-thread numbers are the robust ones (and the baseline's thread count). The
accuracy phases run with one core left to the other processes. ``conf/`` is copied at the
start, so edits to the working tree during a run do not change what it composes; partial
results go to ``bench.partial.json`` after each phase.

``--memory --pulses N``: runs the passband level (envelope, float32) on N pulses
(``N/--pulses-per-trial`` trials x ``--pulses-per-trial`` pulses, default 10) with
``sim.max_memory_gb=--max-memory-gb`` (2) in a subprocess, and reports its peak resident
memory (``VmHWM`` from /proc/self/status at the end) next to that of the same subprocess on
one trial; then one trial of ``--single-trial-pulses`` (2048) pulses, more than the budget
holds, so that its pulses run in chunks; with ``--compare-malloc`` also the main run with
glibc's mmap threshold pinned (``MALLOC_MMAP_THRESHOLD_=65536``), which separates heap
fragmentation from the working set; writes ``benchmarks/results/memory.json`` and the section
"## Memory" of ``--out``.

``--render bench.json``: re-renders the sections and figures from saved numbers (no
measurements; the verdicts are recomputed with this code, and the sections say so).
"""
