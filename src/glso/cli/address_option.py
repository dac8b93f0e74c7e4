"""The ``--address`` option of the commands that can run their work on a Ray cluster (``--backend
ray``; ``glso.exec``): ``collect``, ``optimize`` and ``study``."""

from __future__ import annotations

from typing import Annotated

import typer

AddressOpt = Annotated[
    str | None,
    typer.Option("--address", help="With --backend ray: the cluster's HOST:PORT or auto (docs/cluster.md)."),
]
