"""Reading scenarios and writing results: summaries, time series, recordings, figures, run directories."""

__all__: list[str] = []
