"""The paper's tables on our benchmark: methods (a picker + a belief), episodes played through the env
service, saved cells, tables, plots; driven by `ifr reproduce` (services/cli/reproduce.py).

A client of the services, beside the CLI: it reaches them through their APIs only (services/common's
clients), never Redis, and imports no service's package."""
