"""The cases of the bad-input catalogue (tests/test_bad_input.py), by topic."""
