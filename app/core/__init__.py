"""The planning core: pure numerics, importable without FastAPI.

Public entry points are re-exported here so callers write ``from app.core import plan``.
"""
