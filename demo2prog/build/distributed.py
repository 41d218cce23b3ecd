"""Scale-out on Dask distributed: one task per job, on a cluster's worker processes.

Without an address the build starts a LocalCluster on 127.0.0.1 (worker processes on
this machine, one thread each, no dashboard). With `--dask-address tcp://HOST:8786` it
joins a running scheduler; the workers must then see the manifest's files and the cache
directory at the same paths (a shared file system). The cache is safe to share: every
write is a rename.
"""

from __future__ import annotations

from typing import Callable

from demo2prog.build.graph import JobResult, JobSpec, build_job
from demo2prog.diagnostics import DemoError


def _client(workers: int, address: str | None):
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError:
        raise DemoError("--scheduler dask", "needs Dask distributed: pip install 'demo2prog[distributed]'") from None
    if address:
        try:
            return Client(address, timeout="10s"), None
        except OSError as error:
            raise DemoError("--dask-address", f"cannot reach the Dask scheduler at {address} ({error})") from None
    cluster = LocalCluster(
        n_workers=max(1, workers), threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None, silence_logs=40,
    )
    return Client(cluster), cluster


def _init_worker() -> None:
    from demo2prog.build.runner import _worker_init

    _worker_init()


def run_on_dask(specs: list[JobSpec], cache_root: str, options, on_result: Callable[[JobResult], None] | None) -> list[JobResult]:
    from dask.distributed import as_completed

    from demo2prog.build.runner import _skipped

    client, cluster = _client(options.jobs, options.dask_address)
    try:
        client.run(_init_worker)
        futures = {
            client.submit(build_job, spec, cache_root, options.force, key=f"demo2prog-{index}-{spec.job.name}", pure=False): spec
            for index, spec in enumerate(specs)
        }
        results: list[JobResult] = []
        stopping = False
        for future in as_completed(list(futures)):
            spec = futures[future]
            result = _skipped(spec) if future.cancelled() else future.result()
            results.append(result)
            if on_result:
                on_result(result)
            if result.status == "failed" and not options.keep_going and not stopping:
                stopping = True
                for other in futures:
                    if not other.done():
                        other.cancel()
        return results
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
