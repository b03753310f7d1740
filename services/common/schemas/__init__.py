"""The wire models of the system, one type per concept: each is both a server's response (or request)
model and the typed clients' return type. Arrays are ``codec.Array`` fields; no numpy scalars."""
