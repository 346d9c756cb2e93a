"""``mfrsim paper``: the paper's Sec. V end to end (docs/paper-comparison.md).

- :mod:`~sim.paper.config`: what a run computes (:class:`PaperRunConfig`, :func:`quick_config`);
- :mod:`~sim.paper.sections`: Fig. FIMvPert, Table "Masked Sensing Plan", the Algorithm 1/2
  sweeps and Fig. Comparison, on the paper's model (``control.paper_model``);
- :mod:`~sim.paper.plots`: their figures;
- :mod:`~sim.paper.experiments`: :func:`run_paper`, which computes, draws and writes them all.
"""

from sim.paper.config import TABLE_FORMS as TABLE_FORMS
from sim.paper.config import PaperRunConfig as PaperRunConfig
from sim.paper.config import quick_config as quick_config
from sim.paper.experiments import OUTPUTS as OUTPUTS
from sim.paper.experiments import run_paper as run_paper
