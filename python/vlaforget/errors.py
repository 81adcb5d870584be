"""The one exception the reader raises: what was wrong, naming the file, row or field."""


class Error(Exception):
    pass
