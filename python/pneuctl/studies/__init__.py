"""The studies: experiments run on the library, each writing a report.

- :mod:`~pneuctl.studies.reproduce`: the ``pneuctl reproduce`` driver (the
  scenarios, then the contact and fidelity studies);
- :mod:`~pneuctl.studies.scenarios`: the paper's experiments (Figs. 4-8);
- :mod:`~pneuctl.studies.contact`: contact stability on a stiff wall
  (experiments, report, plots, and the linear analysis);
- :mod:`~pneuctl.studies.fidelity`: the paper's tasks on the full plant;
- :mod:`~pneuctl.studies.robustness`: Monte Carlo over a bench's uncertainty;
- :mod:`~pneuctl.studies.bench`: the contact bench the studies share;
- :mod:`~pneuctl.studies.harness`: progress, markdown, writing results.

The library (``pneuctl`` outside this package) imports nothing from here;
``pneuctl.cli`` imports a study inside the command that runs it.
"""
