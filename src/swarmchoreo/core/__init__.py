"""The lowest layer: errors, limits, shared types and the one certified proof engine.

Nothing here imports another swarmchoreo layer; every other package builds on it.
"""
