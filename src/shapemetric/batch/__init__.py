"""Many inputs, one command: the task list, resume by content digest and settings, the
results table, and execution on local processes or a Dask cluster.

A verb gives ``run_batch`` a list of ``Task`` (inputs, outputs, settings) and a job function
that does one of them; the batch layer decides what is already done, runs the rest with a
bounded number in flight, isolates each failure in its own row and writes ``results.csv``.
"""

from shapemetric.batch.inputs import Input, collect_inputs, is_many
from shapemetric.batch.run import BatchReport, Task, run_batch

__all__ = ["BatchReport", "Input", "Task", "collect_inputs", "is_many", "run_batch"]
