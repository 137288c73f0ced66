"""Sweeps of episodes over push magnitude, timing, direction and link, locally or on Dask."""

__all__: list[str] = []
