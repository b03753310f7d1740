"""Evaluation of the paper's tables on our benchmark: methods (a picker + a belief), episodes played
through the env service, saved cells, tables, plots; driven by `ifr reproduce` (services/cli/reproduce.py)."""
