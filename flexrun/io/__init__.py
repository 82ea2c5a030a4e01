"""Reading and writing result files."""

from flexrun.io.hdf5 import ResultFile, read_result, write_result

__all__ = ["ResultFile", "read_result", "write_result"]
