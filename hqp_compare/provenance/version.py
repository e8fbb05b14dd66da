"""The version of hqp_compare (also in ``pyproject.toml``), readable without importing the
package's modules: Dask workers report it, and the executor compares it with its own."""

__version__ = "0.2.0"
