"""Document generators and the numerical stress grid: run from the repository root, not shipped
with the package.

    python -m tools.reproduction          docs/reproduction.md (chapter 3 from conf/, chapter 5 from
                                          the experiments; the chapter-5 prose: tools/chapter5.py)
    python -m tools.receiver_comparison   docs/receivers.md (envelope against I/Q across input powers)
    python -m tools.stress                docs/stress_report.md (the stress grid, ~30 min)
    python -m tools.config_table          README.md's config tables (--write README.md)

They import the library (``torchladar``); the library never imports them.
"""
