"""Helpers written once for every layer: atomic writes (files) and element-wise arithmetic
in cache-sized blocks."""
