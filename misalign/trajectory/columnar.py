"""Placeholder: the columnar reader (filled in below)."""


class ColumnarUnavailable(Exception):
    pass


def columnar_columns(path, name):
    return None
