"""Records of search runs: the record of one step (``glso.records.record``) and the SQLite results
store that keeps every run's records (``glso.records.store``).

This package sits below ``glso.search``: the runner writes records here, and studies, reports and
the command line read them back.
"""

from .record import Record, best_record
from .store import DEFAULT_DB, SCHEMA_VERSION, RunInfo, RunSpec, Store, StoreError

__all__ = [
    "DEFAULT_DB",
    "SCHEMA_VERSION",
    "Record",
    "RunInfo",
    "RunSpec",
    "Store",
    "StoreError",
    "best_record",
]
