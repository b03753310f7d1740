"""What the three services share: wire schemas, the array codec, the error shape, settings, auth,
Redis helpers and typed HTTP clients. Nothing here imports a service package."""
