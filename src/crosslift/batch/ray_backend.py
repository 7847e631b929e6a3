"""The Ray backend (``crosslift batch --ray ADDRESS|local``; ``pip install 'crosslift[ray]'``).

Every mesh is a Ray task (one CPU, a memory request, ``max_retries`` for lost workers and
nodes) that runs :func:`crosslift.batch.worker.run_one`, the same code as a local worker.
Generative priors (``flux``, ``sd``) run as Ray actors with ``num_gpus=1`` that load the model
once and serve the guidance images of every mesh, so on a cluster with GPU and CPU nodes the
images are generated on the GPUs and the solves run on the CPUs. The input meshes and OUT must
be on a file system every node sees under the same path (the tasks write ``OUT/<name>/``; the
driver writes ``results.jsonl``).
"""

from __future__ import annotations

import json
import logging
import os
import socket
import time

from crosslift import signals
from crosslift.batch.local import died_row, timeout_row
from crosslift.batch.worker import remove_partial_files, run_one, test_kill_names
from crosslift.cli.common import prior_options
from crosslift.errors import InputError, require
from crosslift.priors.base import GEOMETRIC, Prior, get_prior

__all__ = ["run_ray", "GPU_PRIORS", "PriorServer", "ActorPrior", "cluster_endpoint", "probe_cluster",
           "CONNECT_TIMEOUT"]

GPU_PRIORS = ("flux", "sd")
# seconds to wait for the cluster's address to answer: ray.init retries an address where
# nothing listens for minutes, one "Failed to connect to GCS" line after another
CONNECT_TIMEOUT = 5.0


def cluster_endpoint(address: str) -> tuple[str, int] | None:
    """``(host, port)`` of a cluster address (``HOST:PORT``, ``ray://HOST:PORT``, ``[IPv6]:PORT``;
    ``auto`` through ``RAY_ADDRESS``), or None where Ray finds the cluster itself (``local``,
    ``auto`` without ``RAY_ADDRESS``) or the address has no port."""
    if address == "auto":
        address = os.environ.get("RAY_ADDRESS", "")
    if not address or address == "local" or address == "auto":
        return None
    rest = address.split("://", 1)[1] if "://" in address else address
    host, sep, port = rest.rstrip("/").rpartition(":")
    if not sep or not port.isdigit():
        return None
    return host.strip("[]") or "127.0.0.1", int(port)


def probe_cluster(address: str, timeout: float = CONNECT_TIMEOUT) -> None:
    """Refuse (InputError, one line) a cluster address where nothing answers within ``timeout``
    seconds, before ray.init would retry it for minutes."""
    end = cluster_endpoint(address)
    if end is None:
        return
    try:
        with socket.create_connection(end, timeout=timeout):
            pass
    except OSError as exc:
        why = f"no answer in {timeout:g} s" if isinstance(exc, TimeoutError) else (
            exc.strerror or str(exc) or type(exc).__name__)
        raise InputError(f"cannot connect to the Ray cluster at {address} ({why}); check the address "
                         "(ray status on the head node) or use --ray local") from exc


class PriorServer:
    """A prior held by a Ray actor: built (the model loaded) once, then asked for the guidance
    of one mesh after another."""

    def __init__(self, name: str, options: dict):
        self.prior = get_prior(name, **options)

    def guidance(self, views, out_dir=None):
        return self.prior.guidance(views, out_dir), os.getpid()


class ActorPrior(Prior):
    """Stand-in for a prior inside a task: forwards :meth:`guidance` to a :class:`PriorServer`."""

    def __init__(self, name: str, actor):
        self.name = name
        self.actor = actor
        self.served_by = None

    def guidance(self, views, out_dir=None):
        import ray
        from ray.exceptions import RayTaskError

        try:
            g, self.served_by = ray.get(self.actor.guidance.remote(views, out_dir))
        except RayTaskError as exc:
            # the prior's own error (e.g. a CrossLiftError with its one-line message), not Ray's wrapper
            cause = getattr(exc, "cause", None)
            if isinstance(cause, Exception):
                raise cause from None
            raise
        return g


_ATTEMPTS = ".ray-attempts"


def _started(job) -> float | None:
    """When the task of ``job`` started its current attempt (the attempt file's time), or None
    while it waits for a CPU or memory: a time limit counts from the start, not the submission."""
    try:
        return os.stat(os.path.join(job.args.out, _ATTEMPTS)).st_mtime
    except OSError:
        return None


def _task(job, actor, test_kill: str = "", driver=None):
    if driver is not None and driver[0] == socket.gethostname():
        # the batch killed in any way (kill -9 included) takes this task with it; on another
        # machine Ray ends the tasks of a driver that is gone
        signals.watch_process(driver[1])
    # Ray does not tell a task which attempt it is: a counter file in the mesh's folder does
    # (the driver removes it before submitting)
    os.makedirs(job.args.out, exist_ok=True)
    path = os.path.join(job.args.out, _ATTEMPTS)
    try:
        with open(path) as fh:
            attempt = int(fh.read().strip() or 0) + 1
    except (OSError, ValueError):
        attempt = 1
    with open(path, "w") as fh:
        fh.write(str(attempt))
    prior = ActorPrior(job.args.prior, actor) if actor is not None else None
    row = run_one(job, prior=prior, attempt=attempt, test_kill=test_kill)
    try:
        os.unlink(path)
    except OSError:
        pass
    return row


def _prior_key(job) -> str:
    return json.dumps([job.args.prior, prior_options(job.args)], sort_keys=True, default=str)


def _uses_actor(job, mode: str) -> bool:
    prior = getattr(job.args, "prior", None)
    if not prior or prior in GEOMETRIC:
        return False
    return mode == "on" or (mode == "auto" and prior in GPU_PRIORS)


def _make_actors(ray, jobs, mode: str, say) -> dict:
    """``prior key -> [actor handles]`` for the meshes whose prior runs in actors."""
    if mode == "off":
        return {}
    gpus = int(ray.cluster_resources().get("GPU", 0))
    keys: dict = {}
    for job in jobs:
        if _uses_actor(job, mode):
            try:
                keys.setdefault(_prior_key(job), job)
            except InputError:
                continue  # the task reports the bad prior options of this mesh
    if not keys:
        return {}
    if gpus < len(keys):
        if mode == "auto" and gpus == 0:
            say("the cluster has no GPU: the generative prior runs inside each task")
            return {}
        raise InputError(f"{len(keys)} different prior settings need one GPU each for their model, the cluster "
                         f"has {gpus}; run them as separate batches (or --prior-actors off)")
    per = max(1, gpus // len(keys))
    # a lost actor (a GPU out of memory, a lost node) is started again, its calls retried
    server = ray.remote(num_gpus=1, max_restarts=2, max_task_retries=2)(PriorServer)
    actors = {}
    for key, job in keys.items():
        actors[key] = [server.remote(job.args.prior, prior_options(job.args)) for _ in range(per)]
        say(f"prior '{job.args.prior}': {per} actor(s) with one GPU each")
    return actors


def run_ray(jobs, on_row, stop, address: str = "local", n_jobs: int | None = None, retries: int = 1,
            task_memory_gb: float = 2.0, prior_actors: str = "auto", log=None) -> None:
    """Run ``jobs`` as Ray tasks on the cluster at ``address`` (``local``: start one here).

    At most ``n_jobs`` tasks are in flight (default: the cluster's CPUs), so that an interrupt
    leaves few meshes running and the rows come in input order, roughly.
    """
    ray = require("ray", "ray", "crosslift batch --ray")
    say = log or (lambda text: None)
    started = not ray.is_initialized()
    if started:
        probe_cluster(address)
        kw = dict(logging_level=logging.WARNING, include_dashboard=False, log_to_driver=False)
        try:
            ray.init(address=address, **kw)  # "local" starts a new one-machine cluster
        except (ConnectionError, RuntimeError, ValueError) as exc:
            raise InputError(f"cannot connect to the Ray cluster at {address} ({str(exc).splitlines()[0]}); "
                             "check the address (ray status) or use --ray local") from exc
    try:
        _run(ray, jobs, on_row, stop, n_jobs, retries, task_memory_gb, prior_actors, say)
    finally:
        if started:
            ray.shutdown()


def _run(ray, jobs, on_row, stop, n_jobs, retries, task_memory_gb, prior_actors, say) -> None:
    from ray.exceptions import GetTimeoutError, RayError, TaskCancelledError

    cpus = int(ray.cluster_resources().get("CPU", 1))
    limit = n_jobs or max(1, cpus)
    actors = _make_actors(ray, jobs, prior_actors, say)
    task = ray.remote(_task).options(num_cpus=1, memory=int(task_memory_gb * 2**30), max_retries=retries,
                                     retry_exceptions=False)
    kill = test_kill_names()
    driver = (socket.gethostname(), os.getpid())
    queue = list(reversed(jobs))
    inflight: dict = {}  # ObjectRef -> (job, submitted at)
    turn: dict = {}
    try:
        while queue or inflight:
            stop.drain(say)
            if stop.abort:
                break
            while queue and len(inflight) < limit and not stop.requested:
                job = queue.pop()
                actor = None
                if _uses_actor(job, prior_actors):
                    try:
                        pool = actors.get(_prior_key(job))
                    except InputError:
                        pool = None
                    if pool:
                        k = turn.get(id(pool), 0)
                        turn[id(pool)] = k + 1
                        actor = pool[k % len(pool)]
                try:
                    os.unlink(os.path.join(job.args.out, _ATTEMPTS))
                except OSError:
                    pass
                inflight[task.remote(job, actor, kill, driver)] = (job, time.monotonic())
            if not inflight:
                break
            done, _ = ray.wait(list(inflight), num_returns=1, timeout=0.25)
            for ref in done:
                job, t0 = inflight.pop(ref)
                try:
                    on_row(ray.get(ref, timeout=60))
                except (TaskCancelledError, GetTimeoutError):
                    continue
                except RayError as exc:
                    first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
                    on_row(died_row(job, retries + 1, f"{type(exc).__name__}: {first}", time.monotonic() - t0))
            for ref, (job, _) in list(inflight.items()):
                started = _started(job) if job.time_limit else None
                if started is not None and time.time() - started > job.time_limit:
                    ray.cancel(ref, force=True)
                    inflight.pop(ref)
                    remove_partial_files(job.args.out)
                    on_row(timeout_row(job, 1, time.time() - started))
    finally:
        for ref, (job, _) in inflight.items():
            ray.cancel(ref, force=True)
            remove_partial_files(job.args.out)
