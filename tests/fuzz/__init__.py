"""Black-box fuzzing of every service (docs/fuzzing.md): ``python -m tests.fuzz`` (``make fuzz``) and a short
run in ``make test`` (test_fuzz.py)."""
