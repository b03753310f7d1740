"""Policy servers that speak the remote-evaluation protocol (services/common/schemas/policy.py): a
reference one (our method through the model service) and a random one. Both are what the tests submit,
and templates for participants' own servers."""
