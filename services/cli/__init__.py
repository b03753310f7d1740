"""The `ifr` command line: the local stack, status, tokens, and (from other modules) data and evaluation."""
