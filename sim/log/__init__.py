"""The MCAP run log (DESIGN §7): schemas, recorder, reader.

- :mod:`~sim.log.schemas`: one versioned JSON Schema per topic and the registry of all
  topics a run writes (:func:`run_registry`);
- :mod:`~sim.log.recorder`: :class:`Recorder`, the crash-safe writer (a context manager,
  metadata first, periodic flushes);
- :mod:`~sim.log.reader`: :func:`load_log`, which recovers every intact chunk and record of
  a damaged or truncated file (:mod:`~sim.log.scan`, a resynchronising record scan) and
  says what was lost (:mod:`~sim.log.loss`: per damaged byte range and in total).
"""

from sim.log.reader import RunLog as RunLog
from sim.log.reader import load_log as load_log
from sim.log.recorder import Recorder as Recorder
from sim.log.schemas import SchemaRegistry as SchemaRegistry
from sim.log.schemas import TopicSchema as TopicSchema
from sim.log.schemas import default_registry as default_registry
