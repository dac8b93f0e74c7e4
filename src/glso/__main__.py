"""``python -m glso`` runs the command line."""

from glso.cli import main

main()
