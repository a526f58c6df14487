"""Many recordings at once on Dask distributed: jobs, the worker task, the cluster, the table.

``tcmap batch`` maps each recording as ``tcmap map`` does, one task per recording, on a local
cluster of worker processes or an existing Dask cluster. Data flows ``batch → pipeline``.
"""

from tcmap_cli.batch.cluster import open_client
from tcmap_cli.batch.jobs import BATCH_METHODS, Job, make_jobs, read_list, unique_names
from tcmap_cli.batch.run import run_batch, write_table
from tcmap_cli.batch.tasks import BATCH_FIELDS, run_job

__all__ = [
    "BATCH_FIELDS",
    "BATCH_METHODS",
    "Job",
    "make_jobs",
    "open_client",
    "read_list",
    "run_batch",
    "run_job",
    "unique_names",
    "write_table",
]
