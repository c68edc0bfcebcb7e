"""citrus-planner: collision-free motion planning for a citrus-picking EC63 arm."""

__version__ = "0.1.0"
