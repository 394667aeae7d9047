"""What a bad setting or input raises, for every entry point's error edge: a bad value, or a
path that is missing, of the wrong kind, or not readable or writable. The scripts
(``experiments.common.guarded``) and the ``superedge`` CLI end on one of these in one line
with exit status :data:`USAGE_EXIT`."""

INPUT_ERRORS = (
    ValueError,
    FileNotFoundError,
    FileExistsError,
    NotADirectoryError,
    IsADirectoryError,
    PermissionError,
)
USAGE_EXIT = 2  # the exit status of a bad setting or input, every script's
