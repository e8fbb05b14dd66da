"""What a run's numbers were made with: the package's version (:mod:`.version`) and the
installed versions of the packages behind them (:mod:`.versions`). Imports nothing: Dask workers
read both without the package's modules."""
