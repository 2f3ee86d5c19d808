"""Studies at scale: ``dualarm-study SPEC -o DIR`` (``python -m dualarm_sim.study``) (docs/studies.md).

A study runs one scenario many times, with parameters drawn at random or laid on a grid
by a YAML spec, on every local core or on a Dask cluster, and reports how far the
controller holds: divergence, tracking, internal force, chattering, effort. By concern:

- :mod:`.spec`: the spec, its validation against the one schema, every run's values;
- :mod:`.distributions`: how one parameter varies (a grid or a distribution) and its draws;
- :mod:`.engine`: Dask distributed (a local cluster, or ``--scheduler``), batches;
- :mod:`.results`: one run's row, the journal of finished rows, ``results.parquet``;
- :mod:`.summary` and :mod:`.plots`: ``summary.json``/``.md`` and the figures;
- :mod:`.progress`, :mod:`.cli`: the command; :mod:`.bench`: ``dualarm_sim.bench --study``.

Dask, pyarrow and matplotlib are imported only when a study runs (the ``study`` and
``plot`` extras): the library works without them.
"""

from dualarm_sim.experiments.study.results import METRICS, STATUSES, Journal, run_one
from dualarm_sim.experiments.study.spec import SpecError, StudySpec, bundled_studies, load_spec, spec_from_dict

__all__ = ["METRICS", "STATUSES", "Journal", "SpecError", "StudySpec", "bundled_studies", "load_spec",
           "run_one", "spec_from_dict"]
