"""Reference implementations the tests compare warpbump against (imported as ``oracles.*``;
tests/conftest.py puts tests/ on sys.path)."""
