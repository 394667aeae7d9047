"""Core: what every stage shares, below the data flow.

In: a stage's frozen config dataclass (its fields and defaults, the one source of its keys).
Out: its ``ml_collections.ConfigDict`` section and the dataclass read back from a section
(``sections.to_section`` / ``sections.from_section``), one error naming the key; the errors
that count as a bad setting or input at every entry point (``errors``); atomic JSON files
(``files``); a program as a list of steps, each an artifact folder keyed by its settings and
skipped, refused or made again by rule (``steps``).
"""
