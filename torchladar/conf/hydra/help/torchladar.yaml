# torchladar's --help (selected in config.yaml). tests/test_help.py checks that the groups list
# every option in torchladar/conf/ and that every example composes and validates.
app_name: torchladar
header: ""
footer: ""
template: |
  torchladar: a batched PyTorch simulator of a coherent laser radar receiver, the 1319 nm
  chirped-AM system of the PhD thesis "Computer Simulations for Ladar Transceiver Performance"
  (260 MHz / 40 us chirp, optical heterodyne, envelope or I/Q detection, dechirp, FFT, coherent
  integration), with the thesis's chapter-3 link budget beside it. A noise ensemble runs in one
  batched pass on a CPU or a GPU, at a fidelity from the faithful 10 GS/s passband chain to a
  closed form; each run logs the link budget, its plan and a report (console and app.log) and
  writes results.json and figures into its run directory, runs/<date>/<time>/.

  Usage: python -m torchladar [group=option ...] [key=value ...]     (or: torchladar ...)
         python -m torchladar -m key=a,b,c ...     a sweep: one job per combination

  == Config groups (group=option) ==
    system        thesis_link_budget (default), thesis_simulation
                  the ladar: laser, chirp, LO, photodiode, RF filters (chapter 3 / section 5.3)
    scene         thesis_600km (default)
                  the target: range, range gate, reflectivity, input power (null: link budget)
    receiver      envelope (default), iq
                  the thesis's envelope detector or a linear I/Q receiver; estimator, Pfa, CFAR
    sim           default (default)
                  fidelity (passband/if/baseband/beat/rician/budget/auto), trials, pulses,
                  seed, dtype, device, memory and run-time limits, per-trial
                  table, the objective returned to a sweeper
    budget        physical (default), thesis
                  the link budget's conventions: physical, or the numbers printed in the thesis
    impairments   none (default)
                  speckle/glint targets, laser phase noise, Doppler, turbulence (keys of it:
                  impairments.target=speckle, impairments.laser_linewidth_hz=1e4, ...)
    experiment    none (default), adc, batch_sweep, chirp_nonlinearity, excess_pulse, fmcw, homodyne,
                  impairment_doppler, impairment_phase_noise, impairment_speckle, impairment_turbulence,
                  integration, lo_rin, lo_snr, mdp_lo, mdp_modulation, mdp_nep, multimode, noise_tables,
                  range_accuracy, range_doppler, roc, scan
                  the thesis's chapter-5 tables and figures, the impairment studies, the
                  LO's intensity noise with one photodiode or a balanced pair (lo_rin), a
                  nonlinear chirp with and without the reference correction (chirp_nonlinearity),
                  an ADC after LPF2: output SNR against bits and full scale (adc),
                  homodyne I/Q with a 90-degree optical hybrid against heterodyne (homodyne),
                  a multimode receiver: Pd of M speckle modes against SNR (multimode),
                  a scanning range imager over a 3-D scene: images, point clouds (scan),
                  FMCW against the pulsed stretch mode at equal average power (fmcw),
                  and a pulse longer than the processed window: straddle, SNR, resolution (excess_pulse)
    hydra/launcher  local, slurm (submitit), joblib (pip install "torchladar[sweep]")

  Every key is typed and checked before anything runs; python -m torchladar --cfg job prints
  the composed config (every key with its value).

  == Examples ==
    # the thesis scene: 600 km, link-budget power, envelope receiver, passband fidelity
    python -m torchladar
    # the linear I/Q receiver
    python -m torchladar receiver=iq
    # the closed form: no random numbers; tens of milliseconds of arithmetic (its run time), seconds in
    # all (Python's imports, torch's and scipy.stats's among them)
    python -m torchladar sim.fidelity=budget
    # the cheapest fidelity level that is exact for this scene, 1000 trials
    python -m torchladar receiver=iq sim.fidelity=auto sim.trials=1000
    # set the input power, integrate more pulses
    python -m torchladar scene.input_power_dbm=-80 sim.pulses=100
    # the section-5.3 parameter set and the link budget as the thesis prints it
    python -m torchladar system=thesis_simulation budget=thesis
    # chapter 5: thermal and shot noise tables 5-1 to 5-4 (closed form)
    python -m torchladar experiment=noise_tables
    # chapter 5: minimum detectable power against LO power (table 5-8)
    python -m torchladar experiment=mdp_lo
    # the LO's intensity noise against LO power: one photodiode or a balanced pair
    python -m torchladar experiment=lo_rin
    # a nonlinear chirp (100 kHz quadratic bow): sidelobes and width, with and without correction
    python -m torchladar experiment=chirp_nonlinearity
    # an ADC after LPF2: output SNR against its bits and its full scale, beside the closed form
    python -m torchladar experiment=adc
    # homodyne I/Q (a 90-degree optical hybrid) against heterodyne: output SNR against power
    python -m torchladar experiment=homodyne
    # one homodyne scene (the LO at the carrier: no IF, I and Q at the photodiodes)
    python -m torchladar receiver=iq sim.fidelity=baseband system.if_offset_hz=0
    # a multimode receiver: Pd of a speckle target for M = 1, 2, 4, 8 modes, simulated and closed form
    python -m torchladar experiment=multimode
    # one scene through a 4-mode receiver, each mode against its own LO, powers summed
    python -m torchladar receiver=iq sim.fidelity=beat impairments.target=speckle system.receiver_modes=4 system.mode_combining=incoherent receiver.estimator=parabolic
    # FMCW (the sweeps back to back) against the pulsed stretch mode at equal average power
    python -m torchladar experiment=fmcw
    # one FMCW scene: a sawtooth at 100 % duty, dechirped against the transmitted sweep (a gate at 0)
    python -m torchladar receiver=iq sim.fidelity=baseband system.waveform=fmcw system.pri_s=40e-6 scene.gate_m=0 scene.range_m=150
    # a pulse longer than the processed window: the straddle it buys back, the SNR and resolution it costs
    python -m torchladar experiment=excess_pulse
    # one scene: the 40 us chirp processed over its last 38 us (full overlap over 300 m beyond the gate)
    python -m torchladar receiver=iq sim.fidelity=baseband system.processing_window_s=38e-6 scene.gate_m=0 scene.range_m=150
    # one scene through a 6-bit ADC of full scale 0.5 uA (I and Q each)
    python -m torchladar receiver=iq sim.fidelity=baseband receiver.adc_bits=6 receiver.adc_full_scale_a=5e-7
    # one scene with a sinusoidal chirp error and the reference-chirp correction
    python -m torchladar receiver=iq sim.fidelity=baseband system.chirp_nonlinearity_model=sinusoidal system.reference_correction=true
    # a balanced receiver with a noisy LO, one scene
    python -m torchladar receiver=iq sim.fidelity=beat system.lo_rin_db_hz=-150 receiver.balanced=true
    # impairments: glint and speckle targets against the thesis's deterministic return
    python -m torchladar experiment=impairment_speckle
    # one speckle scene with the I/Q receiver
    python -m torchladar receiver=iq sim.fidelity=beat impairments.target=speckle
    # a power sweep, one job per power, into runs/power
    python -m torchladar -m sim.fidelity=budget scene.input_power_dbm=-110,-100,-90 hydra.sweep.dir=runs/power
    # the sweep as one table (sweep.csv, sweep.parquet) and figures
    torchladar-collect runs/power
    # a sweep run in parallel on this machine (pip install "torchladar[sweep]")
    python -m torchladar -m hydra/launcher=joblib sim.fidelity=budget system.lo_power_w=5e-5,5e-4,5e-3
    # a long run; if it is interrupted, the same line resumes it from its finished chunks
    python -m torchladar sim.trials=2000 hydra.run.dir=runs/long
    # quiet: warnings only, on the console and in app.log
    python -m torchladar hydra.job_logging.root.level=WARNING
    # verbose: torchladar's debug records too (the composed config)
    python -m torchladar hydra.verbose=torchladar
    # print the composed config, run nothing
    python -m torchladar --cfg job receiver=iq

  A sweep rerun into the same hydra.sweep.dir runs only the jobs that are not complete.
  Hydra's own flags (--cfg, --info, --multirun, ...) and groups: python -m torchladar --hydra-help
  Documentation: README.md and docs/ (conventions.md, sweeps.md, physics.md, ...).
