"""Mapping: quarter-sphere viewpoints (viewpoints.py) and the semantic map of a plant.

Import what you need from the submodules (``p2ag.mapping.semantic_map``, ``p2ag.mapping.sphere``);
this package imports nothing heavy on its own.
"""
