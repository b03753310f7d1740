"""The procedural IFR benchmark: rooms of real meshes, sampled to point clouds, with
ground-truth inter-object functional relations and object states.

Entry points: `store.BenchmarkStore` (list, load, generate), `dynamics.observe` (what an
interaction reveals), `scene.Scene` (the data), `grammar.GRAMMAR` (the one table of relation types).
Pipeline: rooms.py (pools) -> compose.py (layout.py, controls.py place and bind) -> relations.py
(grammar instances) -> generate.py (Scene, ids shuffled) -> store.py (safetensors + JSON cache).
"""
