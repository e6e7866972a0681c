# Hand-written stub of the compiled module travrs._core (crates/trav-py).
# Checked against the module by tests/test_stubs.py (mypy.stubtest).

__version__: str

def set_num_threads(n: int) -> None: ...
def get_num_threads() -> int: ...
