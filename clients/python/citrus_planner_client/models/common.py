# Generated from app/models/common.py by clients/python/sync_models.py: edit the service's schema, then run it.
"""Number types shared by the schemas: finite floats, 3-vectors, six-joint configurations.

Everything here is a plain JSON type (lists of floats), never a numpy array: the OpenAPI
schema stays exact and the schemas import nothing heavier than pydantic.
"""

from __future__ import annotations

from typing import Annotated

from pydantic import Field

from citrus_planner_client.models._defaults import MAX_COORDINATE  # pure Python: the schemas stay light

NQ = 6
"""Joints of the EC63 arm; every configuration in a request or response has this length."""


Finite = Annotated[float, Field(allow_inf_nan=False)]
"""A finite float: NaN and +/-Infinity are refused with ``non_finite``."""

Coordinate = Annotated[float, Field(allow_inf_nan=False, ge=-MAX_COORDINATE, le=MAX_COORDINATE)]
"""A workspace coordinate in metres, robot base frame."""

Vec3 = Annotated[list[Coordinate], Field(min_length=3, max_length=3)]
"""A point ``[x, y, z]`` in metres, robot base frame."""

Direction = Annotated[
    list[Annotated[float, Field(allow_inf_nan=False, ge=-1e3, le=1e3)]],
    Field(min_length=3, max_length=3),
]
"""A direction ``[ux, uy, uz]`` (any non-zero length; normalised by the planner)."""

Joints = Annotated[
    list[Finite],
    Field(
        min_length=NQ,
        max_length=NQ,
        description="Joint configuration, radians, joint1..joint6.",
        examples=[[0.0, 0.0, 0.0, 0.0, 0.0, 0.0]],
    ),
]
"""Exactly six finite joint values, radians."""

Radius = Annotated[float, Field(allow_inf_nan=False, gt=0.0, le=10.0)]
"""A radius in metres, strictly positive."""
