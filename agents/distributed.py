"""Ray for ``ctr-oct benchmark`` and ``ctr-oct sweep``: started on loopback, one thread per process.

Ray is an optional dependency (the ``scale`` extra, :func:`install_hint`) imported by
:func:`ray_module` only. Two settings keep a Ray node of this machine on the loopback
interface, checked with ``ss -ltnp`` on Ray 2.61 (see docs/agents.md):

- ``RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0`` (read when ``ray`` is imported): Ray then takes
  127.0.0.1 as the node address, and the GCS, raylet, workers and agents listen on 127.0.0.1
  only. ``--node-ip-address 127.0.0.1`` or ``_node_ip_address="127.0.0.1"`` alone is *not*
  enough: Ray swaps a loopback address for the machine's external one and its gRPC servers
  listen on every interface;
- ``include_dashboard=False``: no dashboard web server.

``RAY_USAGE_STATS_ENABLED=0`` turns off Ray's usage reports (no traffic off this machine).
Each process a run starts (the trainer and its ``SubprocVecEnv`` workers) gets
:data:`THREAD_ENV`: one BLAS / OpenMP / numba thread, so that the CPUs a task reserves are the
CPUs it uses (runs do not oversubscribe the cores).
"""

from __future__ import annotations

import os
from pathlib import Path
from types import ModuleType
from typing import Any

LOOPBACK_ENV = {"RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0", "RAY_USAGE_STATS_ENABLED": "0"}
THREAD_ENV = {
    "OMP_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
    "NUMBA_NUM_THREADS": "1",
}
LOOPBACK = "127.0.0.1"


def install_hint(extra: str = "scale") -> str:
    """How to install ``extra``: into this source checkout (``pip install -e``) when the package
    runs from one, else from the package index (an installed wheel)."""
    root = Path(__file__).resolve().parent.parent
    pyproject = root / "pyproject.toml"
    checkout = pyproject.is_file() and 'name = "ctr-oct-env"' in pyproject.read_text("utf-8")
    if checkout:
        return f'pip install -e "{root}[{extra}]"' if root != Path.cwd() else (
            f'pip install -e ".[{extra}]"')  # fmt: skip
    return f'pip install "ctr-oct-env[{extra}]"'


def ray_module() -> ModuleType:
    """``import ray`` with the loopback settings set first (a clear error if it is absent)."""
    for key, value in LOOPBACK_ENV.items():
        os.environ.setdefault(key, value)
    try:
        import ray
    except ImportError as err:
        raise ValueError(f"this command needs Ray: {install_hint()} ({err})") from None
    from ray._private import ray_constants

    if ray_constants.ENABLE_RAY_CLUSTER:
        # ray was imported before these settings (or they were overridden): a node started from
        # this process would listen on every interface, so refuse rather than expose it
        raise ValueError(
            "Ray was imported with RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER unset or 1; a local node "
            "would listen on every interface. Set RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0 first."
        )
    return ray


def start_ray(address: str | None = None, num_cpus: int | None = None) -> tuple[ModuleType, bool]:
    """Connect to ``address`` (or ``RAY_ADDRESS``), else start a local Ray on loopback.

    Returns (the ray module, whether this call started Ray and so must shut it down).
    """
    ray = ray_module()
    if ray.is_initialized():
        return ray, False
    address = address or os.environ.get("RAY_ADDRESS") or None
    common: dict[str, Any] = {
        "runtime_env": {"env_vars": dict(THREAD_ENV)},
        "log_to_driver": False,
        "configure_logging": False,
    }
    if address:
        if num_cpus is not None:
            raise ValueError("--cpus applies to a local Ray only; the cluster has its own")
        ray.init(address=address, **common)
    else:
        cpus = num_cpus if num_cpus is not None else os.cpu_count() or 1
        if cpus < 1:
            raise ValueError(f"--cpus must be at least 1, got {cpus}")
        ray.init(
            num_cpus=cpus,
            include_dashboard=False,
            _node_ip_address=LOOPBACK,
            **common,
        )
    return ray, True
