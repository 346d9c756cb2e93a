"""Parameter studies (DESIGN §8, docs/studies.md): sweep -> point -> pipeline -> report.

- :mod:`~sim.study.spec`: the study file, its sweep and the tasks (point, scenario, seed);
- :mod:`~sim.study.points`: the registry of point functions (``engine``, ``paper-model``),
  each ending in the same analysis pipeline as ``mfrsim run`` (:mod:`sim.analysis`);
- :mod:`~sim.study.execute`: process pool or Dask, resumable point store;
- :mod:`~sim.study.report`: aggregation, CSV and JSON; :mod:`~sim.study.figures`: one
  figure per question (:mod:`~sim.study.questions`, the study file's ``[[questions]]``);
- :mod:`~sim.study.runner`: :func:`run_study`, the four together;
- :mod:`~sim.study.replot`: :func:`replot_study` rewrites a finished study's report from
  its stored points, computing nothing, matching them within their variant
  (:mod:`~sim.study.variants`).
"""

from sim.errors import StudyFileError as StudyFileError
from sim.errors import StudyRunError as StudyRunError
from sim.study.dataset import StudyDataset as StudyDataset
from sim.study.dataset import load_dataset as load_dataset
from sim.study.replot import replot_study as replot_study
from sim.study.runner import StudyResult as StudyResult
from sim.study.runner import run_study as run_study
from sim.study.spec import StudySpec as StudySpec
from sim.study.spec import load_study as load_study
