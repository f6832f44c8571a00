"""Code the tests share that is not a test: helpers imported as ``support.<module>``."""
