"""``mfrsim paper``: the paper's Sec. V end to end (docs/paper-comparison.md).

- :mod:`~sim.paper.experiments`: Fig. FIMvPert, Table "Masked Sensing Plan", the
  Algorithm 1/2 sweeps and Fig. Comparison, on the paper's model (``control.paper_model``);
- :mod:`~sim.paper.plots`: their figures.
"""

from sim.paper.experiments import OUTPUTS as OUTPUTS
from sim.paper.experiments import TABLE_FORMS as TABLE_FORMS
from sim.paper.experiments import PaperRunConfig as PaperRunConfig
from sim.paper.experiments import quick_config as quick_config
from sim.paper.experiments import run_paper as run_paper
