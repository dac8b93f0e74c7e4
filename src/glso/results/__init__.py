"""Results: the SQLite store of runs and evaluations, reports and figures."""

from .store import DEFAULT_DB, SCHEMA_VERSION, RunInfo, RunSpec, Store, StoreError

__all__ = ["DEFAULT_DB", "SCHEMA_VERSION", "RunInfo", "RunSpec", "Store", "StoreError"]
