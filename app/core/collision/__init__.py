"""Collision: the PSE scene, capsule distances, the certification kernel and coal validation."""
