"""What the forkserver of ``rigctl batch analyze``'s local cluster imports before it forks the
workers (``rigctl.cli._batch.local_cluster``): the analysis stack (numpy, pandas, scipy,
matplotlib with the Agg backend, pyarrow, rigctl's analysis and its numba-compiled model).

Imported once, in one process; every worker forked from it starts with these modules in memory
instead of importing them itself (about 10 s of CPU per worker on a 2-core machine).
"""

from __future__ import annotations

import pyarrow.parquet  # noqa: F401  (the characteristics file of every task)

import rigctl.analysis  # (pipeline, report; numpy, pandas, scipy)
import rigctl.analysis.plots.analysis  # (matplotlib, Agg)
import rigctl.analysis.rest
import rigctl.cli._batch  # (the task itself)
import rigctl.model.strut  # noqa: F401  (numba: the model comparison)
