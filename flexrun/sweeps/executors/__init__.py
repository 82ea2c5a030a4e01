"""Running jobs: a backend protocol, two backends (local processes, Dask) and one driver loop.

=================  ===========================================================================
:mod:`.base`       :class:`Backend` (the protocol and its rules), :class:`BackendEvent`
:mod:`.jobs`       :class:`Job`, :class:`JobGroup`, :class:`Outcome`, :func:`run_job` (what
                   runs on a worker)
:mod:`.local`      :class:`LocalPool`: worker processes on this machine
:mod:`.dask`       :class:`DaskPool`: a Dask ``distributed`` cluster
:mod:`.driver`     :func:`execute`: the loop that drives any backend and handles failures
=================  ===========================================================================

Nothing here knows about sweeps: a job is one resolved config and the store it writes to.
"""

from flexrun.sweeps.executors.base import Backend, BackendEvent, default_workers
from flexrun.sweeps.executors.dask import DaskPool
from flexrun.sweeps.executors.driver import Execution, JobEvent, execute
from flexrun.sweeps.executors.jobs import (
    Job,
    JobGroup,
    Outcome,
    group_jobs,
    record_failure,
    run_group,
    run_job,
    single_threaded_blas,
    warm_up,
)
from flexrun.sweeps.executors.local import LocalPool

__all__ = ["Backend", "BackendEvent", "JobEvent", "Job", "JobGroup", "Outcome", "Execution",
           "group_jobs", "run_group", "run_job",
           "record_failure", "warm_up", "single_threaded_blas", "LocalPool", "DaskPool",
           "execute", "default_workers"]
